#include "serialize/archive.h"

#include <caffe2/serialize/inline_container.h>
#include <caffe2/serialize/read_adapter_interface.h>
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <map>
#include <memory>
#include <string_view>
#include <tuple>

#include "util/atomic_file.h"
#include "util/error.h"

namespace tulip {

namespace {

using caffe2::serialize::ReadAdapterInterface;

// miniz asks for ranges from a corrupt directory too: never read past the end.
class BytesAdapter final : public ReadAdapterInterface {
 public:
  explicit BytesAdapter(std::string_view bytes) : bytes_(bytes) {}
  size_t size() const override { return bytes_.size(); }
  size_t read(uint64_t pos, void* buf, size_t n, const char* = "") const override {
    if (pos >= bytes_.size()) return 0;
    size_t k = std::min<uint64_t>(n, bytes_.size() - pos);
    std::memcpy(buf, bytes_.data() + pos, k);
    return k;
  }

 private:
  std::string_view bytes_;
};

// A file read where asked (pread): each record goes once from the page
// cache into its own buffer, and the whole file is never held in memory.
// Short at the end of the file and where a read fails (miniz calls read
// from C: nothing may be thrown through it; its short-read error names the record).
class FileAdapter final : public ReadAdapterInterface {
 public:
  explicit FileAdapter(const std::string& path) : fd_(::open(path.c_str(), O_RDONLY | O_CLOEXEC)) {
    if (fd_ < 0) throw file_error(path, std::string("cannot open: ") + std::strerror(errno));
    struct stat st {};
    const bool ok = ::fstat(fd_, &st) == 0;
    const int err = errno;
    if (ok && S_ISREG(st.st_mode)) {
      size_ = uint64_t(st.st_size);
      return;
    }
    ::close(fd_);  // read_torch_archive asks for regular files only: another took its place
    throw file_error(path, ok ? std::string("is not a regular file") : "cannot stat: " + std::string(std::strerror(err)));
  }
  ~FileAdapter() override { ::close(fd_); }
  FileAdapter(const FileAdapter&) = delete;
  FileAdapter& operator=(const FileAdapter&) = delete;
  size_t size() const override { return size_; }
  size_t read(uint64_t pos, void* buf, size_t n, const char* = "") const override {
    size_t done = 0;
    while (done < n && pos + done < size_) {
      const ssize_t k = ::pread(fd_, static_cast<char*>(buf) + done, n - done, off_t(pos + done));
      if (k < 0 && errno == EINTR) continue;
      if (k <= 0) break;  // an I/O error, or the file shrank while read
      done += size_t(k);
    }
    return done;
  }

 private:
  int fd_;
  uint64_t size_ = 0;
};

// The last bytes of an archive, from `base` to the end, read through an
// adapter; positions are the file's. extend(p) reads from p on.
class ArchiveEnd {
 public:
  ArchiveEnd(const ReadAdapterInterface& in, uint64_t length, const std::string& name)
      : in_(in), name_(name), size_(in.size()) {
    extend(size_ - std::min<uint64_t>(size_, length));
  }
  uint64_t size() const { return size_; }
  void extend(uint64_t from) {
    if (from >= base_ && !bytes_.empty()) return;
    std::string b(size_t(size_ - from), '\0');
    if (in_.read(from, &b[0], b.size()) != b.size()) throw file_error(name_, "read failed (or the file shrank while read)");
    bytes_ = std::move(b), base_ = from;
  }
  // Callers check that [p, p + n) lies in [base, size).
  uint32_t u16(uint64_t p) const { return uint32_t(byte(p)) | uint32_t(byte(p + 1)) << 8; }
  uint32_t u32(uint64_t p) const { return u16(p) | u16(p + 2) << 16; }
  uint64_t u64(uint64_t p) const { return u32(p) | uint64_t(u32(p + 4)) << 32; }
  std::string text(uint64_t p, size_t n) const { return bytes_.substr(size_t(p - base_), n); }
  bool holds(uint64_t p, uint64_t n) const { return p >= base_ && p <= size_ && size_ - p >= n; }

 private:
  uint8_t byte(uint64_t p) const { return uint8_t(bytes_[size_t(p - base_)]); }
  const ReadAdapterInterface& in_;
  const std::string& name_;
  uint64_t size_, base_ = 0;
  std::string bytes_;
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
void zip64_sizes(const ArchiveEnd& b, uint64_t extra, size_t len, ZipEntry& e, const std::string& name) {
  for (uint64_t q = extra; q + 4 <= extra + len;) {
    const size_t id = b.u16(q), n = b.u16(q + 2);
    if (q + 4 + n > extra + len) break;
    if (id == 1) {
      uint64_t r = q + 4;
      if (e.size == 0xffffffffu && r + 8 <= q + 4 + n) e.size = b.u64(r), r += 8;
      if (e.packed == 0xffffffffu && r + 8 <= q + 4 + n) e.packed = b.u64(r);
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
// folder ("x/data/0" -> "data/0"). Only the end of the file is read: the end
// record (in its last 64 KiB), then from the directory's start on.
std::map<std::string, ZipEntry> zip_directory(const ReadAdapterInterface& in, const std::string& name) {
  const char* bad = "corrupt or truncated checkpoint archive: bad zip central directory";
  ArchiveEnd b(in, 22 + 65535 + 20, name);  // end record, its comment, the zip64 locator before it
  uint64_t eocd = UINT64_MAX;
  for (uint64_t p = b.size() >= 22 ? b.size() - 22 : 0; b.holds(p, 4); --p) {
    if (b.u32(p) == 0x06054b50u) {
      eocd = p;
      break;
    }
    if (p == 0 || b.size() - p > 22 + 65535) break;
  }
  if (eocd == UINT64_MAX || !b.holds(eocd, 22)) throw file_error(name, bad);
  uint64_t count = b.u16(eocd + 10), off = b.u32(eocd + 16);
  if (count == 0xffff || off == 0xffffffffu) {  // zip64: its own end record
    if (eocd < 20 || !b.holds(eocd - 20, 20) || b.u32(eocd - 20) != 0x07064b50u) throw file_error(name, bad);
    const uint64_t z = b.u64(eocd - 12);
    if (z > b.size() || b.size() - z < 56) throw file_error(name, bad);
    b.extend(z);
    if (b.u32(z) != 0x06064b50u) throw file_error(name, bad);
    count = b.u64(z + 32);
    off = b.u64(z + 48);
  }
  if (count > b.size() / 46 || off > b.size()) throw file_error(name, bad);  // each entry takes 46 bytes at least
  b.extend(off);
  std::map<std::string, ZipEntry> entries;
  uint64_t p = off;
  for (uint64_t i = 0; i < count; ++i) {
    if (!b.holds(p, 46) || b.u32(p) != 0x02014b50u) throw file_error(name, bad);
    const size_t n = b.u16(p + 28), extra = b.u16(p + 30), comment = b.u16(p + 32);
    if (!b.holds(p, 46 + n + extra)) throw file_error(name, bad);
    ZipEntry e;
    e.method = uint16_t(b.u16(p + 10));
    e.crc = b.u32(p + 16);
    e.packed = b.u32(p + 20);
    e.size = b.u32(p + 24);
    if (e.packed == 0xffffffffu || e.size == 0xffffffffu) zip64_sizes(b, p + 46 + n, extra, e, name);
    const std::string rec = b.text(p + 46, n);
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

const char* const kCorrupt = "corrupt or truncated checkpoint archive";

const ZipEntry& zip_entry(const std::map<std::string, ZipEntry>& dir, const std::string& record,
                          const std::string& name) {
  auto it = dir.find(record);
  if (it == dir.end()) throw file_error(name, "record " + record + " is not in the zip directory");
  return it->second;
}

void check_crc(const ZipEntry& entry, const std::string& record, const void* data, size_t n, const std::string& name) {
  uLong c = crc32(0L, Z_NULL, 0);
  const auto* bytes = static_cast<const Bytef*>(data);
  for (size_t done = 0; done < n;) {  // crc32 takes uInt lengths
    const uInt step = static_cast<uInt>(std::min<size_t>(n - done, 1u << 30));
    c = crc32(c, bytes + done, step);
    done += step;
  }
  if (uint32_t(c) != entry.crc)
    throw file_error(name, "record " + record + " fails its CRC-32 check (corrupt file)");
}

// Records of 2 MiB and more are read into memory of their own, asked for in
// huge pages: a large checkpoint's time to read went mostly to the first
// touch of fresh 4 KiB pages (a 434 MB checkpoint on the 2-core machine:
// pread 1.05 s and a CRC over the fresh pages 0.49 s; into huge pages
// 0.08-0.67 s and 0.07 s). Where the system gives none it is plain memory.
constexpr size_t kHugePage = size_t(2) << 20;
#ifdef TULIP_FUZZ_BUILD  // its small inputs take this path too
constexpr size_t kOwnRecordsFrom = 64;
#else
constexpr size_t kOwnRecordsFrom = kHugePage;
#endif

struct Mapping {
  void* start;
  size_t length;
};

void unmap(void* ctx) {
  auto* m = static_cast<Mapping*>(ctx);
  ::munmap(m->start, m->length);
  delete m;
}

// n bytes, aligned to a huge page; an empty DataPtr where mmap fails.
c10::DataPtr huge_page_buffer(size_t n) {
  const size_t length = (n + kHugePage - 1) / kHugePage * kHugePage;
  auto mapping = std::make_unique<Mapping>();
  void* raw = ::mmap(nullptr, length + kHugePage, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (raw == MAP_FAILED) return {};
  const auto base = reinterpret_cast<uintptr_t>(raw);
  const uintptr_t head = (kHugePage - base % kHugePage) % kHugePage;  // the rest, kHugePage - head, trails
  if (head > 0) ::munmap(raw, head);
  ::munmap(reinterpret_cast<void*>(base + head + length), kHugePage - head);
  void* p = reinterpret_cast<void*>(base + head);
  ::madvise(p, length, MADV_HUGEPAGE);  // a hint: fine to be refused
  *mapping = {p, length};
  return c10::DataPtr(p, mapping.release(), &unmap, c10::Device(c10::kCPU));
}

// A stored record's bytes: large ones read straight from where the archive
// holds them into huge pages, others through the archive reader.
std::tuple<c10::DataPtr, size_t> read_record(caffe2::serialize::PyTorchStreamReader& reader,
                                             const ReadAdapterInterface& in, const std::string& record,
                                             const ZipEntry& entry, const std::string& name) {
  if (entry.size < kOwnRecordsFrom) return archive_call(name, kCorrupt, [&] { return reader.getRecord(record); });
  const uint64_t at = archive_call(name, kCorrupt, [&] { return reader.getRecordOffset(record); });
  if (at > in.size() || in.size() - at < entry.size)
    throw file_error(name, "record " + record + " lies past the end of the file");
  c10::DataPtr buf = huge_page_buffer(size_t(entry.size));
  if (!buf) return archive_call(name, kCorrupt, [&] { return reader.getRecord(record); });
  if (in.read(at, buf.get(), size_t(entry.size)) != entry.size)
    throw file_error(name, "read of record " + record + " failed (or the file shrank while read)");
  return {std::move(buf), size_t(entry.size)};
}

// The unpickled root of the archive `in` reads.
pickle::Value parse_archive(const std::shared_ptr<ReadAdapterInterface>& in, const std::string& name) {
  const uint64_t file_size = in->size();
  char head[2] = {0, 0};
  in->read(0, head, std::min<uint64_t>(2, file_size));
  if (file_size >= 2 && static_cast<uint8_t>(head[0]) == 0x80 && file_size < 4 + 2)
    throw file_error(name, "truncated file");
  if (file_size >= 2 && static_cast<uint8_t>(head[0]) == 0x80)
    throw file_error(name, "legacy (pre-1.6, non-zip) torch.save format is not supported; re-save it with a newer PyTorch");
  if (file_size < 22 || head[0] != 'P' || head[1] != 'K')
    throw file_error(name, "not a torch.save zip archive (no zip signature)");
  const auto crcs = archive_call(name, kCorrupt, [&] { return zip_directory(*in, name); });  // before the reader: it reads records as it opens
  auto reader = archive_call(name, kCorrupt, [&] { return std::make_unique<caffe2::serialize::PyTorchStreamReader>(in); });
  if (!archive_call(name, kCorrupt, [&] { return reader->hasRecord("data.pkl"); }))
    throw file_error(name, "archive has no data.pkl (is this a torch.save file?)");
  auto [pkl_ptr, pkl_size] = archive_call(name, kCorrupt, [&] { return reader->getRecord("data.pkl"); });
  check_crc(zip_entry(crcs, "data.pkl", name), "data.pkl", pkl_ptr.get(), pkl_size, name);
  std::string pkl(static_cast<const char*>(pkl_ptr.get()), pkl_size);
  auto load = [&](const std::string& key, torch::ScalarType dtype, int64_t numel) {
    if (key.empty() || key.find('/') != std::string::npos || key.find("..") != std::string::npos)
      throw file_error(name, "bad storage key '" + key + "'");
    std::string record = "data/" + key;
    if (!archive_call(name, kCorrupt, [&] { return reader->hasRecord(record); }))
      throw file_error(name, "missing storage record " + record);
    if (static_cast<uint64_t>(numel) > file_size / c10::elementSize(dtype))
      throw file_error(name, "storage " + record + " claims " + std::to_string(numel) + " elements, more than the file holds");
    const ZipEntry& entry = zip_entry(crcs, record, name);
    auto [ptr, size] = read_record(*reader, *in, record, entry, name);
    check_crc(entry, record, ptr.get(), size, name);
    size_t want = static_cast<size_t>(numel) * c10::elementSize(dtype);
    if (size != want)
      throw file_error(name, "storage " + record + " has " + std::to_string(size) + " bytes, the pickle says " +
                                 std::to_string(want));
    // The record's buffer becomes the tensor's storage: no second copy.
    c10::Storage storage(c10::Storage::use_byte_size_t(), size, std::move(ptr), /*allocator=*/nullptr,
                         /*resizable=*/false);
    return torch::empty({0}, torch::TensorOptions().dtype(dtype)).set_(storage, 0, {numel}, {1});
  };
  return pickle::parse(pkl, load, name);
}

}  // namespace

pickle::Value parse_torch_archive(std::string_view bytes, const std::string& name) {
  return parse_archive(std::make_shared<BytesAdapter>(bytes), name);
}

pickle::Value read_torch_archive(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode)) return parse_archive(std::make_shared<FileAdapter>(path), path);
  const std::string bytes = read_file(path);  // a pipe whole; or the error of what cannot be read
  return parse_archive(std::make_shared<BytesAdapter>(bytes), path);
}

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
