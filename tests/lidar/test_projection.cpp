// Projection against the reference's fixtures (SPEC §1) and self-consistency.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "lidar/npy.h"
#include "lidar/projection.h"
#include "util/atomic_file.h"

using namespace tulip;

namespace {

const std::string kDir = std::string(TULIP_FIXTURES) + "/projection/";

// Max |ours - reference| over all points, same order.
double max_point_error(const std::vector<float>& xyz, const NpyArray& ref) {
  EXPECT_EQ(ref.shape.size(), 2u);
  EXPECT_EQ(ref.dim(1), 3u);
  EXPECT_EQ(xyz.size(), ref.size());
  double worst = 0;
  for (size_t i = 0; i < std::min(xyz.size(), ref.size()); ++i)
    worst = std::max(worst, std::fabs(double(xyz[i]) - double(ref.data[i])));
  return worst;
}

void check_fixture(const std::string& image, const std::string& points, const SensorProfile& p) {
  const NpyArray img = read_npy(kDir + image);
  ASSERT_EQ(img.shape, (std::vector<size_t>{size_t(p.rows), size_t(p.cols)}));
  const NpyArray ref = read_npy(kDir + points);
  EXPECT_LE(max_point_error(unproject_normalized(img.data.data(), p), ref), 1e-4) << image;

  // The metre form gives the same points.
  RangeImage ri(p.rows, p.cols);
  for (size_t i = 0; i < ri.size(); ++i) ri.range[i] = img.data[i] * p.max_range;
  const PointCloud pc = unproject(ri, p);
  std::vector<float> xyz;
  for (const Point& q : pc.points) xyz.insert(xyz.end(), {q.x, q.y, q.z});
  EXPECT_LE(max_point_error(xyz, ref), 1e-4) << image;
}

PointCloud read_bin(const std::string& path) {
  const std::string b = read_file(path);
  PointCloud c;
  c.points.resize(b.size() / 16);
  std::memcpy(c.points.data(), b.data(), c.points.size() * 16);
  return c;
}


}  // namespace

TEST(Projection, KittiImageToPointsMatchesReference) {
  check_fixture("kitti_image_64x1024.npy", "kitti_points.npy", builtin_profile("kitti"));
}

TEST(Projection, CarlaImageToPointsMatchesReference) {
  check_fixture("carla_image_32x2048.npy", "carla_points.npy", builtin_profile("carla", 32, 2048));
}

TEST(Projection, DurlarImageToPointsMatchesReferenceDestaggered) {
  check_fixture("durlar_image_128x2048.npy", "durlar_points.npy", builtin_profile("durlar"));
}

TEST(Projection, KittiBinMatchesReferenceImage) {
  const SensorProfile p = builtin_profile("kitti");
  ProjectStats st;
  const RangeImage img = project(read_bin(kDir + "kitti_scan.bin"), p, &st);
  const NpyArray ref = read_npy(kDir + "kitti_scan_range_intensity_64x1024x2.npy");
  ASSERT_EQ(ref.shape, (std::vector<size_t>{64, 1024, 2}));
  size_t occupied_mismatch = 0, occupied = 0;
  double worst_r = 0, worst_i = 0;
  for (size_t i = 0; i < img.size(); ++i) {
    const bool ours = img.range[i] != 0.f || img.intensity[i] != 0.f;
    const bool theirs = ref.data[2 * i] != 0.f || ref.data[2 * i + 1] != 0.f;
    occupied += theirs;
    if (ours != theirs) ++occupied_mismatch;
    worst_r = std::max(worst_r, double(std::fabs(img.range[i] - ref.data[2 * i])));
    worst_i = std::max(worst_i, double(std::fabs(img.intensity[i] - ref.data[2 * i + 1])));
  }
  EXPECT_GT(occupied, 10000u);
  EXPECT_EQ(occupied_mismatch, 0u);
  EXPECT_LE(worst_r, 1e-5);
  EXPECT_LE(worst_i, 1e-5);
  EXPECT_EQ(st.input, 120000u);
  EXPECT_EQ(st.non_finite, 0u);
  EXPECT_EQ(st.projected + st.out_of_view, st.input);
}
