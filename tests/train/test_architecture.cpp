// The network a training run builds from a request: presets at the data's
// sizes, field overrides, checkpoints' architectures, the baselines' rules.
#include <gtest/gtest.h>

#include <filesystem>

#include "model/checkpoint.h"
#include "model/config.h"
#include "model/tulip.h"
#include "tests/train/train_fixture.h"
#include "train/architecture.h"
#include "util/error.h"

using namespace tulip;

TEST(Architecture, PresetAtTheDataSizesWithFieldsChanged) {
  ArchitectureRequest r;
  r.preset = "tulip_base";
  r.tulip.embed_dim = 24;
  r.tulip.depths = {2, 2};
  r.tulip.heads = {2, 4};
  r.tulip.drop_path = 0.0;
  r.tulip.no_log = true;
  const Architecture a = training_architecture(r, {16, 256}, {64, 256});
  EXPECT_EQ(a.name, "tulip_base");
  ASSERT_EQ(a.spec.kind, ModelKind::tulip);
  const ModelConfig& m = a.spec.tulip;
  EXPECT_EQ(m.img_size, (Size2{16, 256}));
  EXPECT_EQ(m.target_img_size, (Size2{64, 256}));
  EXPECT_EQ(m.embed_dim, 24);
  EXPECT_EQ(m.depths, (std::vector<int64_t>{2, 2}));
  EXPECT_FALSE(m.log_transform);
  EXPECT_EQ(m.drop_path_rate, 0.0);
  // An impossible combination is refused before anything is built.
  r.tulip.heads = {5, 4};
  EXPECT_THROW(training_architecture(r, {16, 256}, {64, 256}), UsageError);
}

TEST(Architecture, FineTuningTakesTheCheckpointsArchitectureAtTheDataSizes) {
  const auto dir = tulip::testing::scratch("architecture_init");
  ModelConfig c = preset("tulip_base", {16, 1024}, {64, 1024});
  c.embed_dim = 8;
  c.depths = {2, 2};
  c.num_heads = {1, 2};
  const std::string ck = (dir / "small.pth").string();
  save_checkpoint(ck, *make_tulip(c, 3));
  ArchitectureRequest r;
  r.init = ck;
  const Architecture a = training_architecture(r, {16, 128}, {64, 128});
  EXPECT_EQ(a.name, ck);
  EXPECT_EQ(a.spec.tulip.embed_dim, 8);
  EXPECT_EQ(a.spec.tulip.img_size, (Size2{16, 128}));
  // Not a LiDAR-SR checkpoint: the error names the file.
  r.kind = ModelKind::lidarsr;
  try {
    training_architecture(r, {16, 128}, {64, 128});
    ADD_FAILURE() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find(ck), std::string::npos) << e.what();
  }
}

TEST(Architecture, BaselinesTakeTheirAuthorsArchitectureAndOnlyADropout) {
  ArchitectureRequest r;
  r.kind = ModelKind::iln;
  r.dropout = 0.3;
  const Architecture a = training_architecture(r, {16, 256}, {64, 256});
  EXPECT_EQ(a.name, "iln");
  EXPECT_EQ(a.spec.iln.dropout, 0.3);
  EXPECT_EQ(a.spec.high(), (Size2{64, 256}));
  for (auto change : {+[](ArchitectureRequest& q) { q.preset = "tulip_base"; },
                      +[](ArchitectureRequest& q) { q.config_file = "tiny.json"; },
                      +[](ArchitectureRequest& q) { q.tulip.embed_dim = 16; },
                      +[](ArchitectureRequest& q) { q.tulip.no_log = true; }}) {
    ArchitectureRequest q;
    q.kind = ModelKind::lidarsr;
    change(q);
    try {
      training_architecture(q, {16, 256}, {64, 256});
      ADD_FAILURE() << "no error";
    } catch (const UsageError& e) {
      EXPECT_NE(std::string(e.what()).find("TULIP's"), std::string::npos) << e.what();
    }
  }
}
