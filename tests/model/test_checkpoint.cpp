// Checkpoint files: reading the reference's archives, writing our own, the
// pickle subset (never executing anything), corrupt and truncated archives.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <caffe2/serialize/inline_container.h>

#include <filesystem>
#include <fstream>
#include <thread>

#include "model/checkpoint.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "tests/support/scratch.h"

using namespace tulip;
namespace fs = std::filesystem;
using namespace std::string_literals;

namespace {

std::string fixture(const std::string& name) { return std::string(TULIP_FIXTURES) + "/parity/" + name + "/checkpoint.pth"; }

std::string temp_path(const std::string& name) {
  static const fs::path dir = tulip::testing::scratch("checkpoint");  // one folder for the binary
  return (dir / name).string();
}

// A torch.save-style archive with the given pickle and storage records.
std::string archive_with(const std::string& pkl, const std::vector<std::pair<std::string, std::string>>& records = {}) {
  std::string out;
  caffe2::serialize::PyTorchStreamWriter w([&](const void* d, size_t n) {
    out.append(static_cast<const char*>(d), n);
    return n;
  });
  w.writeRecord("data.pkl", pkl.data(), pkl.size());
  for (auto& [k, v] : records) w.writeRecord(k, v.data(), v.size());
  w.writeEndOfFile();
  return out;
}

pickle::Value parse_only(const std::string& pkl) {
  return pickle::parse(pkl, [](const std::string&, torch::ScalarType t, int64_t n) {
    return torch::zeros({n}, torch::TensorOptions().dtype(t));
  }, "test.pkl");
}

// Structure of a value tree: kinds, keys, tensor dtypes and shapes.
std::string structure(const pickle::Value& v, int depth = 0) {
  using pickle::Kind;
  if (depth > 50) return "...";
  std::string s = v->describe();
  if (v->is(Kind::tensor)) {
    s += std::string("<") + c10::toString(v->tensor.scalar_type());
    for (auto d : v->tensor.sizes()) s += "," + std::to_string(d);
    s += ">";
  } else if (v->is(Kind::integer)) {
    s += "=" + std::to_string(v->i);
  } else if (v->is(Kind::string)) {
    s += "=" + v->s;
  } else if (v->is(Kind::floating)) {
    s += "=" + std::to_string(v->f);
  } else if (v->is(Kind::boolean)) {
    s += v->b ? "=1" : "=0";
  }
  for (auto& e : v->items) s += " [" + structure(e, depth + 1) + "]";
  for (auto& [k, e] : v->entries) s += " {" + structure(k, depth + 1) + ":" + structure(e, depth + 1) + "}";
  if (v->state) s += " state(" + structure(v->state, depth + 1) + ")";
  return s;
}

TEST(Pickle, ReadsReferenceCheckpointStructure) {
  auto root = read_torch_archive(fixture("tulip_small"));
  ASSERT_TRUE(root->is(pickle::Kind::dict));
  for (auto key : {"model", "optimizer", "epoch", "scaler", "args"}) EXPECT_TRUE(root->get(key)) << key;
  EXPECT_TRUE(root->get("model")->ordered);
  EXPECT_EQ(root->get("epoch")->i, 7);
  auto args = root->get("args");
  EXPECT_EQ(args->describe(), "object argparse.Namespace");
  ASSERT_TRUE(args->attributes());
  EXPECT_EQ(args->attributes()->get("model_select")->s, "custom");
  EXPECT_DOUBLE_EQ(root->get("scaler")->get("scale")->f, 65536.0);
  auto table = root->get("model")->get("layers.0.blocks.0.attn.relative_position_bias_table");
  ASSERT_TRUE(table && table->is(pickle::Kind::tensor));
  EXPECT_EQ(table->tensor.sizes(), (std::vector<int64_t>{45, 1}));
}

TEST(Pickle, RewrittenFixtureHasSameStructure) {
  auto root = read_torch_archive(fixture("tulip_small"));
  std::string path = temp_path("rewrite.pth");
  write_torch_archive(path, root);
  auto again = read_torch_archive(path);
  EXPECT_EQ(structure(again), structure(root));
  auto a = root->get("model"), b = again->get("model");
  for (size_t i = 0; i < a->entries.size(); ++i)
    EXPECT_TRUE(torch::equal(a->entries[i].second->tensor, b->entries[i].second->tensor));
  fs::remove(path);
}

TEST(Pickle, ValueTreeRoundTrip) {
  using namespace pickle;
  auto t = torch::arange(12, torch::kFloat64).view({3, 4}).t();  // non-contiguous
  Value v = dict({{string("a"), list({integer(-5), integer(300), integer(70000), integer(int64_t{1} << 40),
                                      integer(-(int64_t{1} << 50)), floating(0.1), boolean(true), none()})},
                  {integer(3), tuple({string("x"), tensor(t), tensor(torch::tensor(7.0f))})},
                  {string("ns"), object("argparse", "Namespace", dict({{string("lr"), floating(5e-4)}}))}},
                 true);
  std::vector<std::pair<std::string, torch::Tensor>> storages;
  std::string pkl = write(v, storages);
  ASSERT_EQ(storages.size(), 2u);
  Value back = pickle::parse(pkl, [&](const std::string& key, torch::ScalarType, int64_t) {
    return storages.at(std::stoul(key)).second.reshape({-1});
  }, "rt");
  EXPECT_EQ(structure(back), structure(v));
  EXPECT_TRUE(torch::equal(back->entries[1].second->items[1]->tensor, t));
  EXPECT_EQ(back->entries[1].second->items[2]->tensor.dim(), 0);
}

TEST(Pickle, NeverExecutesGlobals) {
  std::string marker = temp_path("pwned");
  fs::remove(marker);
  // os.system("touch marker") and builtins.eval("...") as plain REDUCE pickles.
  std::string cmd = "touch " + marker;
  std::string sys = "\x80\x02" "cos\nsystem\n(X" + std::string(1, static_cast<char>(cmd.size())) + std::string(3, '\0') +
                    cmd + "tR.";
  auto v = parse_only(sys);
  EXPECT_EQ(v->describe(), "object os.system");
  ASSERT_EQ(v->items.size(), 1u);
  EXPECT_EQ(v->items[0]->s, cmd);
  EXPECT_FALSE(fs::exists(marker));
  std::string code = "__import__('os').system('" + cmd + "')";
  std::string ev = "\x80\x02" "cbuiltins\neval\n(X" + std::string(1, static_cast<char>(code.size())) +
                   std::string(3, '\0') + code + "tR.";
  EXPECT_EQ(parse_only(ev)->describe(), "object builtins.eval");
  EXPECT_FALSE(fs::exists(marker));
  // As a whole checkpoint, and hidden inside a state dict: refused with the key.
  std::string path = temp_path("evil.pth");
  write_atomic(path, archive_with(sys));
  try {
    read_checkpoint(path);
    FAIL() << "accepted a pickle that is an os.system call";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("os.system"), std::string::npos) << e.what();
  }
  std::string sd = "\x80\x02}(X\x05\0\0\0modelccollections\nOrderedDict\n)R(X\x01\0\0\0wcos\nsystem\n(X\x02\0\0\0lstRuu."s;
  write_atomic(path, archive_with(sd));
  try {
    read_checkpoint(path);
    FAIL() << "accepted an os.system call as a tensor";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("'w' is a object os.system"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos);
  }
  EXPECT_FALSE(fs::exists(marker));
  fs::remove(path);
}

TEST(Pickle, MalformedPicklesAreDataErrors) {
  std::vector<std::string> bad = {
      "",                                   // empty
      "\x80\x02",                           // no STOP
      "\x80\x02" "a.",                      // APPEND on empty stack
      "\x80\x02]h\x05.",                    // undefined memo
      "\x80\x02X\xff\xff\xff\x7f" "abc.",   // string longer than the buffer
      "\x80\x02\x8a\x09" "123456789.",      // 72-bit integer
      "\x80\x02" "N" "N.",                  // two values at STOP
      "\x80\x02" "(.",                      // mark left open
      "\x80\x02" "\xff.",                   // unknown opcode
      "\x80\x02" "cos\nsys",                // truncated GLOBAL
      "\x80\x02" "K\x01K\x02s.",            // SETITEM on an int
  };
  for (size_t i = 0; i < bad.size(); ++i) EXPECT_THROW(parse_only(bad[i]), DataError) << "case " << i;
  // A tensor that reaches past its storage.
  std::string past = "\x80\x02" "ctorch._utils\n_rebuild_tensor_v2\n((X\x07\0\0\0storagectorch\nFloatStorage\n"
                     "X\x01\0\0\0" "0X\x03\0\0\0cpuK\x04tQK\x02K\x04\x85K\x01\x85\x89)tR."s;
  try {
    parse_only(past);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("past its storage"), std::string::npos) << e.what();
  }
  std::string fits = past;
  fits[fits.find("K\x02K\x04")+1] = 0;  // offset 0: fits
  EXPECT_EQ(parse_only(fits)->tensor.numel(), 4);
}

// Hostile shapes: nesting that would exhaust the stack of any recursive
// walker (and of the destructors), cycles, and floods of values.
TEST(Pickle, DeepNestingCyclesAndFloodsAreDataErrors) {
  auto message = [](const std::string& bytes) {
    try {
      parse_only(bytes);
    } catch (const DataError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  const size_t n = 200000;
  const std::string lists = "\x80\x02" + std::string(n, ']') + std::string(n - 1, 'a') + ".";
  EXPECT_NE(message(lists).find("nested deeper than"), std::string::npos) << message(lists);
  const std::string tuples = "\x80\x02" + std::string(n, '(') + ")" + std::string(n, 't') + ".";
  EXPECT_NE(message(tuples).find("nested deeper than"), std::string::npos) << message(tuples);
  std::string dicts = "\x80\x02}";
  for (size_t k = 1; k < n; ++k) dicts += "K\x00}"s;
  dicts += std::string(n - 1, 's') + ".";
  EXPECT_NE(message(dicts).find("nested deeper than"), std::string::npos) << message(dicts);
  EXPECT_NE(message("\x80\x02]2a."s).find("inside itself"), std::string::npos);  // DUP, APPEND to itself
  // A inside B, then B appended to A through the memo.
  EXPECT_NE(message("\x80\x02]q\x00]h\x00" "aa."s).find("already inside"), std::string::npos);
  std::string flood = "\x80\x02";
  for (int k = 0; k < (5 << 20); ++k) flood += "N0";  // 5 M values, pushed and popped
  flood += "N.";
  EXPECT_NE(message(flood).find("values"), std::string::npos) << message(flood);
  // 900 levels are fine: the bounds leave room for real data.
  const std::string ok = "\x80\x02" + std::string(900, ']') + std::string(899, 'a') + ".";
  EXPECT_EQ(message(ok), "accepted");
}

TEST(Archive, TruncatedAndFlippedCopiesGiveDataErrors) {
  std::string bytes = read_file(fixture("tulip_plain"));
  auto reference = read_checkpoint(fixture("tulip_plain")).model;
  size_t n = bytes.size();
  for (size_t cut : {size_t{0}, size_t{1}, size_t{4}, size_t{30}, size_t{100}, size_t{5000}, n / 3, n / 2, n - 200,
                     n - 22, n - 1}) {
    try {
      parse_torch_archive(bytes.substr(0, cut), "cut.pth");
      ADD_FAILURE() << "truncation at " << cut << " accepted";
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find("cut.pth"), std::string::npos);
    }
  }
  // Flips anywhere: an error naming the file, or (metadata bytes miniz does
  // not check) the same tensors; never a crash or a silently changed weight.
  size_t errors = 0;
  for (size_t pos = 0; pos < n; pos += n / 97 + 1) {
    std::string copy = bytes;
    copy[pos] = static_cast<char>(copy[pos] ^ 0x5a);
    try {
      auto root = parse_torch_archive(copy, "flip.pth");
      auto sd = state_dict_from_value(root->get("model"), "flip.pth");
      ASSERT_EQ(sd.size(), reference.size()) << "flip at " << pos;
      for (size_t i = 0; i < sd.size(); ++i) EXPECT_TRUE(torch::equal(sd[i].second, reference[i].second)) << pos;
    } catch (const DataError& e) {
      ++errors;
      EXPECT_NE(std::string(e.what()).find("flip.pth"), std::string::npos);
    }
  }
  EXPECT_GT(errors, 80u);
  EXPECT_THROW(read_torch_archive("/nonexistent/ck.pth"), DataError);
}

// A file on disk is read record by record where the records lie (never
// whole); a pipe is read whole. Both give what the bytes in memory give,
// and the same errors, naming the file.
TEST(Archive, FilesAndPipesReadAsTheirBytes) {
  tulip::testing::Scratch dir;
  const std::string bytes = read_file(fixture("tulip_plain"));
  const auto reference = read_checkpoint(fixture("tulip_plain")).model;
  auto same = [&](const pickle::Value& root) {
    auto sd = state_dict_from_value(root->get("model"), "x");
    ASSERT_EQ(sd.size(), reference.size());
    for (size_t i = 0; i < sd.size(); ++i) EXPECT_TRUE(torch::equal(sd[i].second, reference[i].second)) << i;
  };
  same(read_torch_archive(fixture("tulip_plain")));
  const std::string fifo = dir / "pipe.pth";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  std::thread writer([&] { std::ofstream(fifo, std::ios::binary) << bytes; });
  same(read_torch_archive(fifo));
  writer.join();
  const size_t n = bytes.size();
  for (size_t cut : {size_t{10}, n / 2, n - 22, n - 1}) {
    write_atomic(dir / "cut.pth", bytes.substr(0, cut));
    EXPECT_THROW(
        try { read_torch_archive(dir / "cut.pth"); } catch (const DataError& e) {
          EXPECT_NE(std::string(e.what()).find(dir / "cut.pth"), std::string::npos) << e.what();
          throw;
        },
        DataError)
        << cut;
  }
  std::string flipped = bytes;
  for (size_t i = n / 2; i < n / 2 + 256; ++i) flipped[i] = static_cast<char>(flipped[i] ^ 0x5a);  // in a tensor
  write_atomic(dir / "flip.pth", flipped);
  EXPECT_THROW(read_torch_archive(dir / "flip.pth"), DataError);
  try {
    read_torch_archive(dir.str());
    ADD_FAILURE() << "a folder was read";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("is a folder"), std::string::npos) << e.what();
  }
}

// Records of 2 MiB and more are read straight into memory of their own
// (aligned to a huge page): whole, CRC-checked, from a file or from bytes.
TEST(Archive, LargeRecordsReadWholeAndChecked) {
  tulip::testing::Scratch dir;
  const int64_t mib = int64_t(1) << 18;  // floats in a MiB
  std::vector<std::pair<pickle::Value, pickle::Value>> entries;
  std::vector<torch::Tensor> want;
  for (int64_t numel : {3 * mib + 5, 2 * mib, 2 * mib - 1, int64_t(7)}) {
    want.push_back(torch::arange(numel, torch::kFloat).mul_(0.25f));
    entries.emplace_back(pickle::string("t" + std::to_string(numel)), pickle::tensor(want.back()));
  }
  const std::string path = dir / "large.pth";
  write_torch_archive(path, pickle::dict(std::move(entries)));
  const std::string bytes = read_file(path);
  for (const pickle::Value& root : {read_torch_archive(path), parse_torch_archive(bytes, "large.pth")}) {
    ASSERT_EQ(root->entries.size(), want.size());
    for (size_t i = 0; i < want.size(); ++i) {
      const torch::Tensor& t = root->entries[i].second->tensor;
      EXPECT_TRUE(torch::equal(t, want[i])) << i;
      if (t.nbytes() >= (size_t(2) << 20)) {
        EXPECT_EQ(reinterpret_cast<uintptr_t>(t.data_ptr()) % (2u << 20), 0u) << i;
      }
    }
  }
  const size_t mid = bytes.size() / 3;  // inside the first record (12 MiB)
  std::string flipped = bytes;
  flipped[mid] = static_cast<char>(flipped[mid] ^ 1);
  write_atomic(dir / "flip.pth", flipped);
  for (const std::string& file : {dir / "flip.pth", dir / "cut.pth"}) {
    if (file == dir / "cut.pth") write_atomic(file, bytes.substr(0, mid));
    try {
      read_torch_archive(file);
      ADD_FAILURE() << file << " was read";
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find(file), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(parse_torch_archive(flipped, "flip.pth"), DataError);
}

// tulip_base's shape at 16x256, narrow enough to build in milliseconds.
ModelConfig narrow_base() {
  ModelConfig c = preset("tulip_base", {16, 256}, {64, 256});
  c.embed_dim = 8;
  c.num_heads = {1, 2, 2, 4};
  return c;
}

TEST(Checkpoint, SaveLoadRoundTripIsBitIdentical) {
  const ModelConfig c = narrow_base();
  TulipNet net = make_tulip(c, 11);
  net->eval();
  std::string path = temp_path("rt.pth");
  auto adam_state = pickle::dict({{pickle::integer(0), pickle::dict({{pickle::string("step"), pickle::tensor(torch::tensor(3.0f))},
                                                                     {pickle::string("exp_avg"), pickle::tensor(torch::ones({2, 2}))}})}});
  save_checkpoint(path, *net, {{"optimizer", pickle::dict({{pickle::string("state"), adam_state}})},
                               {"epoch", pickle::integer(4)}});
  TulipNet back = load_tulip(path, "", torch::kCPU);
  EXPECT_EQ(config_to_json(back->config()), config_to_json(c));
  torch::NoGradGuard no_grad;
  auto x = torch::rand({2, 1, 16, 256});
  EXPECT_TRUE(torch::equal(net->forward(x), back->forward(x)));
  Checkpoint ck = read_checkpoint(path);
  EXPECT_EQ(ck.config_source, "tulip_config");
  EXPECT_EQ(ck.get("epoch")->i, 4);
  auto st = ck.get("optimizer")->get("state")->entries.at(0).second;
  EXPECT_FLOAT_EQ(st->get("step")->tensor.item<float>(), 3.0f);
  EXPECT_EQ(st->get("exp_avg")->tensor.sizes(), (std::vector<int64_t>{2, 2}));
  fs::remove(path);
}

TEST(Checkpoint, PlainStateDictFileLoads) {
  auto ck = read_checkpoint(fixture("tulip_plain"));
  std::string path = temp_path("plain.pth");
  write_torch_archive(path, state_dict_value(ck.model));
  Checkpoint plain = read_checkpoint(path);
  EXPECT_FALSE(plain.config.has_value());
  EXPECT_EQ(plain.model.size(), ck.model.size());
  EXPECT_THROW(load_tulip(path, "", torch::kCPU), DataError);  // no architecture known
  TulipNet net = load_tulip(path, std::string(TULIP_FIXTURES) + "/parity/tulip_plain/config.json", torch::kCPU);
  EXPECT_GT(net->parameter_count(), 0);
  fs::remove(path);
}

// A network built to run from a checkpoint takes the checkpoint's tensors
// as its own where they fit (no copy); others (here a float64 one) are
// converted into the network's type. Either way it computes as a copy would.
TEST(Checkpoint, NetworkFromCheckpointSharesItsTensors) {
  const ModelConfig c = narrow_base();
  TulipNet net = make_tulip(c, 12);
  net->eval();
  std::string path = temp_path("share.pth");
  save_checkpoint(path, *net);
  Checkpoint ck = read_checkpoint(path);
  for (auto& [k, t] : ck.model)
    if (k == "norm_up.bias") t = t.to(torch::kDouble);
  Network run = network_from_checkpoint(ck, path, "", torch::kCPU);
  const NamedTensors own = run->state_dict();
  std::map<std::string, torch::Tensor> given(ck.model.begin(), ck.model.end());
  for (auto& [k, t] : own) {
    if (k == "norm_up.bias") {
      EXPECT_NE(t.data_ptr(), given[k].data_ptr());
      EXPECT_EQ(t.scalar_type(), torch::kFloat);
    } else {
      EXPECT_EQ(t.data_ptr(), given[k].data_ptr()) << k;
    }
  }
  TulipNet copied(c);
  load_state_dict(*copied, ck.model, path);
  copied->eval();
  torch::NoGradGuard no_grad;
  auto x = torch::rand({1, 1, 16, 256});
  EXPECT_TRUE(torch::equal(run->forward(x), net->forward(x)));
  EXPECT_TRUE(torch::equal(copied->forward(x), net->forward(x)));
  EXPECT_NE(copied->state_dict()[0].second.data_ptr(), given[copied->state_dict()[0].first].data_ptr());
  fs::remove(path);
}

TEST(Checkpoint, MismatchListsEveryOffendingKey) {
  auto ck = read_checkpoint(fixture("tulip_small"));
  TulipNet net(load_config(std::string(TULIP_FIXTURES) + "/parity/tulip_plain/config.json"));
  try {
    load_state_dict(*net, ck.model, "small.pth");
    FAIL();
  } catch (const DataError& e) {
    std::string m = e.what();
    EXPECT_NE(m.find("small.pth"), std::string::npos);
    EXPECT_NE(m.find("missing final_patch_expanding.expand.weight (expected [256, 16])"), std::string::npos) << m;
    EXPECT_NE(m.find("unexpected ps_head.conv_expand.0.weight (found [384, 24, 1, 1])"), std::string::npos) << m;
    EXPECT_NE(m.find("shape of patch_embed.proj.weight: expected [16, 1, 1, 4], found [24, 1, 1, 8]"),
              std::string::npos)
        << m;
  }
}

TEST(Checkpoint, ArgsWithReferencePresetNames) {
  using namespace pickle;
  auto args = object("argparse", "Namespace",
                     dict({{string("model_select"), string("tulip_large")},
                           {string("img_size_low_res"), list({integer(32), integer(2048)})},
                           {string("img_size_high_res"), list({integer(128), integer(2048)})},
                           {string("window_size"), list({integer(2), integer(8)})},
                           {string("lr"), floating(5e-4)},
                           {string("output_dir"), none()}}));
  ModelConfig c = config_from_args(args, "x.pth");
  EXPECT_EQ(c.num_stages(), 5);
  EXPECT_EQ(c.img_size, (Size2{32, 2048}));
  EXPECT_EQ(c.target_img_size, (Size2{128, 2048}));
  auto unknown = object("argparse", "Namespace", dict({{string("model_select"), string("mystery")}}));
  EXPECT_THROW(config_from_args(unknown, "x.pth"), DataError);
}

}  // namespace
