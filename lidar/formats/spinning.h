// What the decoders of spinning sensors (Velodyne, Hesai) share: the echo a
// dual-return packet gives, the turn a frame makes, each laser's ring, and
// a return's pixel in the frame's image.
#pragma once
#include <algorithm>
#include <cstddef>
#include <string>
#include <vector>

#include "lidar/point_cloud.h"

namespace tulip {

enum class Echo { Strongest, Last };  // which echo of a dual-return packet to keep

// "strongest" or "last"; otherwise a UsageError naming `option`, the setting
// it was given as.
Echo echo_from_name(const std::string& name, const std::string& option);

// The turn a frame's firings make: a frame ends where the azimuth, in
// centidegrees, wraps past 0; it is complete with at least 360 firings
// covering 0..360 deg and no gap wider than 4 of their steps.
struct TurnCoverage {
  double first = 0, last = 0, max_gap = 0;
  bool wraps(double az) const { return az < last - 18000; }
  void start(double az) { first = last = az, max_gap = 0; }
  void add(double az) { max_gap = std::max(max_gap, az - last), last = az; }
  bool complete(size_t firings) const {
    const double thr = firings ? 4 * 36000.0 / double(firings) : 0;
    return firings >= 360 && first <= thr && last >= 36000 - thr && max_gap <= thr;
  }
};

// Each laser's ring: its rank by elevation (0 = lowest; ties keep laser order).
std::vector<int> rings_by_elevation(const std::vector<double>& elevation_deg);

// A return placed in the frame's image: row = rows - 1 - ring, the column its
// azimuth's bin (clockwise from forward, degrees; the rear at column 0), the
// nearer return keeping a shared pixel.
void place_in_image(RangeImage& image, int ring, double azimuth_deg, float dist, float refl);

}  // namespace tulip
