// Built-in sensors beyond the reference's three profiles: beam tables from
// the manufacturers' manuals (lidar/sensor_tables.cpp).
#pragma once
#include <string>
#include <vector>

#include "lidar/profile.h"

namespace tulip {

// Sets `out` to the full-resolution profile of sensor `name` with `cols`
// columns (<= 0: the sensor's default) and returns true; false when `name`
// is not a table sensor. UsageError for columns the sensor cannot have.
bool sensor_table_profile(const std::string& name, int cols, SensorProfile& out);

// "vlp16", "vlp32c", "hdl32", "pandar64", "os1-64", "os1-128".
const std::vector<std::string>& sensor_table_names();

}  // namespace tulip
