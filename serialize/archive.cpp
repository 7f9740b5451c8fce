#include "serialize/archive.h"

#include <caffe2/serialize/inline_container.h>
#include <caffe2/serialize/read_adapter_interface.h>
#include <zlib.h>

#include <algorithm>
#include <cstring>
#include <map>

#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {

namespace {

// miniz asks for ranges from a corrupt directory too: never read past the end.
class BoundedAdapter final : public caffe2::serialize::ReadAdapterInterface {
 public:
  explicit BoundedAdapter(const std::string& bytes) : bytes_(bytes) {}
  size_t size() const override { return bytes_.size(); }
  size_t read(uint64_t pos, void* buf, size_t n, const char* = "") const override {
    if (pos >= bytes_.size()) return 0;
    size_t k = std::min<uint64_t>(n, bytes_.size() - pos);
    std::memcpy(buf, bytes_.data() + pos, k);
    return k;
  }

 private:
  const std::string& bytes_;
};

template <class F>
auto archive_call(const std::string& name, const char* what, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const DataError&) {
    throw;
  } catch (const c10::Error& e) {
    throw file_error(name, std::string(what) + ": " + e.what_without_backtrace());
  } catch (const std::exception& e) {
    throw file_error(name, std::string(what) + ": " + e.what());
  }
}

struct ZipEntry {
  uint32_t crc = 0;
  uint16_t method = 0;
  uint64_t packed = 0, size = 0;
};

// The zip64 sizes of a central directory entry whose 32-bit fields are
// 0xffffffff: extra block 0x0001 holds them (uncompressed, then compressed).
void zip64_sizes(const std::string& b, size_t extra, size_t len, ZipEntry& e, const std::string& name) {
  auto u16 = [&](size_t p) { return uint32_t(uint8_t(b[p])) | uint32_t(uint8_t(b[p + 1])) << 8; };
  auto u64 = [&](size_t p) {
    uint64_t v = 0;
    for (int k = 7; k >= 0; --k) v = v << 8 | uint8_t(b[p + size_t(k)]);
    return v;
  };
  for (size_t q = extra; q + 4 <= extra + len;) {
    const size_t id = u16(q), n = u16(q + 2);
    if (q + 4 + n > extra + len) break;
    if (id == 1) {
      size_t r = q + 4;
      if (e.size == 0xffffffffu && r + 8 <= q + 4 + n) e.size = u64(r), r += 8;
      if (e.packed == 0xffffffffu && r + 8 <= q + 4 + n) e.packed = u64(r);
      return;
    }
    q += 4 + n;
  }
  throw file_error(name, "corrupt checkpoint archive: zip64 sizes missing");
}

// The central directory: CRC-32, method and sizes per record. LibTorch reads
// records with miniz without its CRC checks, so a flipped byte in a tensor
// would otherwise load silently; and the sizes let every record be checked
// against the file before anything is allocated. Keys drop the archive's top
// folder ("x/data/0" -> "data/0").
std::map<std::string, ZipEntry> zip_directory(const std::string& b, const std::string& name) {
  auto u16 = [&](size_t p) { return uint32_t(uint8_t(b[p])) | uint32_t(uint8_t(b[p + 1])) << 8; };
  auto u32 = [&](size_t p) { return u16(p) | u16(p + 2) << 16; };
  const char* bad = "corrupt or truncated checkpoint archive: bad zip central directory";
  size_t eocd = std::string::npos;
  for (size_t p = b.size() >= 22 ? b.size() - 22 : 0;; --p) {
    if (u32(p) == 0x06054b50u) {
      eocd = p;
      break;
    }
    if (p == 0 || b.size() - p > 22 + 65535) break;
  }
  if (eocd == std::string::npos) throw file_error(name, bad);
  uint64_t count = u16(eocd + 10), off = u32(eocd + 16);
  if (count == 0xffff || off == 0xffffffffu) {  // zip64: its own end record
    if (eocd < 20 || u32(eocd - 20) != 0x07064b50u) throw file_error(name, bad);
    uint64_t z = u32(eocd - 12) | uint64_t(u32(eocd - 8)) << 32;
    if (z > b.size() || b.size() - z < 56 || u32(z) != 0x06064b50u) throw file_error(name, bad);
    count = u32(z + 32) | uint64_t(u32(z + 36)) << 32;
    off = u32(z + 48) | uint64_t(u32(z + 52)) << 32;
  }
  if (count > b.size() / 46) throw file_error(name, bad);  // each entry takes 46 bytes at least
  std::map<std::string, ZipEntry> entries;
  uint64_t p = off;
  for (uint64_t i = 0; i < count; ++i) {
    if (p > b.size() || b.size() - p < 46 || u32(p) != 0x02014b50u) throw file_error(name, bad);
    const size_t n = u16(p + 28), extra = u16(p + 30), comment = u16(p + 32);
    if (b.size() - p < 46 + n + extra) throw file_error(name, bad);
    ZipEntry e;
    e.method = uint16_t(u16(p + 10));
    e.crc = u32(p + 16);
    e.packed = u32(p + 20);
    e.size = u32(p + 24);
    if (e.packed == 0xffffffffu || e.size == 0xffffffffu) zip64_sizes(b, p + 46 + n, extra, e, name);
    std::string rec = b.substr(p + 46, n);
    // torch.save stores records uncompressed: anything else, or a record
    // larger than the file, is refused before the archive reader allocates.
    if (e.method != 0)
      throw file_error(name, "record " + rec + " is compressed (method " + std::to_string(e.method) +
                                 "); torch.save archives store records uncompressed");
    if (e.size != e.packed || e.size > b.size())
      throw file_error(name, "record " + rec + " claims " + std::to_string(e.size) + " bytes in a file of " +
                                 std::to_string(b.size()));
    auto slash = rec.find('/');
    entries[slash == std::string::npos ? rec : rec.substr(slash + 1)] = e;
    p += 46 + n + extra + comment;
  }
  return entries;
}

void check_crc(const std::map<std::string, ZipEntry>& dir, const std::string& record, const void* data, size_t n,
               const std::string& name) {
  auto it = dir.find(record);
  if (it == dir.end()) throw file_error(name, "record " + record + " is not in the zip directory");
  uLong c = crc32(0L, Z_NULL, 0);
  const auto* bytes = static_cast<const Bytef*>(data);
  for (size_t done = 0; done < n;) {  // crc32 takes uInt lengths
    const uInt step = static_cast<uInt>(std::min<size_t>(n - done, 1u << 30));
    c = crc32(c, bytes + done, step);
    done += step;
  }
  if (uint32_t(c) != it->second.crc)
    throw file_error(name, "record " + record + " fails its CRC-32 check (corrupt file)");
}

}  // namespace

pickle::Value parse_torch_archive(const std::string& bytes, const std::string& name) {
  if (bytes.size() >= 2 && static_cast<uint8_t>(bytes[0]) == 0x80 && bytes.size() < 4 + 2)
    throw file_error(name, "truncated file");
  if (bytes.size() >= 2 && static_cast<uint8_t>(bytes[0]) == 0x80)
    throw file_error(name, "legacy (pre-1.6, non-zip) torch.save format is not supported; re-save it with a newer PyTorch");
  if (bytes.size() < 22 || bytes.compare(0, 2, "PK") != 0)
    throw file_error(name, "not a torch.save zip archive (no zip signature)");
  const char* corrupt = "corrupt or truncated checkpoint archive";
  const auto crcs = zip_directory(bytes, name);  // before the reader: it reads records as it opens
  auto reader = archive_call(name, corrupt, [&] {
    return std::make_unique<caffe2::serialize::PyTorchStreamReader>(std::make_shared<BoundedAdapter>(bytes));
  });
  if (!archive_call(name, corrupt, [&] { return reader->hasRecord("data.pkl"); }))
    throw file_error(name, "archive has no data.pkl (is this a torch.save file?)");
  auto [pkl_ptr, pkl_size] = archive_call(name, corrupt, [&] { return reader->getRecord("data.pkl"); });
  check_crc(crcs, "data.pkl", pkl_ptr.get(), pkl_size, name);
  std::string pkl(static_cast<const char*>(pkl_ptr.get()), pkl_size);
  auto load = [&](const std::string& key, torch::ScalarType dtype, int64_t numel) {
    if (key.empty() || key.find('/') != std::string::npos || key.find("..") != std::string::npos)
      throw file_error(name, "bad storage key '" + key + "'");
    std::string record = "data/" + key;
    if (!archive_call(name, corrupt, [&] { return reader->hasRecord(record); }))
      throw file_error(name, "missing storage record " + record);
    if (static_cast<uint64_t>(numel) > bytes.size() / c10::elementSize(dtype))
      throw file_error(name, "storage " + record + " claims " + std::to_string(numel) + " elements, more than the file holds");
    auto [ptr, size] = archive_call(name, corrupt, [&] { return reader->getRecord(record); });
    check_crc(crcs, record, ptr.get(), size, name);
    size_t want = static_cast<size_t>(numel) * c10::elementSize(dtype);
    if (size != want)
      throw file_error(name, "storage " + record + " has " + std::to_string(size) + " bytes, the pickle says " +
                                 std::to_string(want));
    auto t = torch::empty({numel}, torch::TensorOptions().dtype(dtype));
    if (size) std::memcpy(t.data_ptr(), ptr.get(), size);
    return t;
  };
  return pickle::parse(pkl, load, name);
}

pickle::Value read_torch_archive(const std::string& path) { return parse_torch_archive(read_file(path), path); }

std::string encode_torch_archive(const pickle::Value& root, const std::string& archive_name) {
  std::vector<std::pair<std::string, torch::Tensor>> storages;
  std::string pkl = pickle::write(root, storages);
  std::string out;
  {
    caffe2::serialize::PyTorchStreamWriter writer([&](const void* data, size_t n) {
      out.append(static_cast<const char*>(data), n);
      return n;
    });
    (void)archive_name;  // the writer names the folder "archive" when writing to a function
    writer.writeRecord("data.pkl", pkl.data(), pkl.size());
    writer.writeRecord("byteorder", "little", 6);
    for (auto& [key, t] : storages)
      writer.writeRecord("data/" + key, t.data_ptr(), static_cast<size_t>(t.numel()) * t.element_size());
    writer.writeEndOfFile();
  }
  return out;
}

void write_torch_archive(const std::string& path, const pickle::Value& root) {
  std::string bytes;
  try {
    bytes = encode_torch_archive(root);
  } catch (const c10::Error& e) {
    throw file_error(path, std::string("cannot encode checkpoint: ") + e.what_without_backtrace());
  }
  write_atomic(path, bytes);
}

}  // namespace tulip
