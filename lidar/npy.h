// NumPy .npy arrays (format v1, v2 and v3 headers).
// Reading converts any float/int dtype and C or Fortran order to a C-order
// float32 buffer; writing produces v1 '<f4' C-order files NumPy opens.
#pragma once
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "util/atomic_file.h"  // Durability

namespace tulip {

struct NpyArray {
  std::vector<size_t> shape;
  std::vector<float> data;  // C order
  std::string dtype;        // as found in the file, e.g. "<f2"

  size_t size() const;
  size_t dim(size_t i) const { return shape.at(i); }
};

// Throws DataError "<path>: <problem>" on bad magic, header, dtype, size.
NpyArray read_npy(const std::string& path);
NpyArray parse_npy(const std::string& bytes, const std::string& name_for_errors);

// IEEE half precision <-> float (float_to_half rounds to nearest even).
float half_to_float(uint16_t h);
uint16_t float_to_half(float f);

// Atomic write (temporary + rename).
void write_npy(const std::string& path, const float* data, const std::vector<size_t>& shape,
               Durability durability = Durability::Now);
inline void write_npy(const std::string& path, const NpyArray& a) { write_npy(path, a.data.data(), a.shape); }
std::string encode_npy(const float* data, const std::vector<size_t>& shape);

}  // namespace tulip
