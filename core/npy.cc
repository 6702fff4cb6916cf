#include "core/npy.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zip.h>

#include <array>
#include <atomic>
#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <limits>
#include <memory>
#include <optional>
#include <random>
#include <set>

#include "core/error.h"

namespace geolift {

static_assert(std::endian::native == std::endian::little,
              "npy.cc keeps array bytes as they are in memory: a little-endian host");

namespace {

namespace fs = std::filesystem;

constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicSize = 6;
constexpr size_t kAlign = 64;                  // numpy's ARRAY_ALIGN
constexpr size_t kGrowthAxisMaxDigits = 21;    // numpy 1.24's spare room in the shape
constexpr uint64_t kMaxHeaderBytes = 1 << 26;  // a header beyond 64 MiB is not a real one

struct DtypeInfo {
  NpyDtype dtype;
  const char* descr;
  const char* name;
  size_t size;
  bool is_float;
};

constexpr DtypeInfo kDtypes[] = {
    {NpyDtype::kFloat32, "<f4", "float32", 4, true},
    {NpyDtype::kFloat64, "<f8", "float64", 8, true},
    {NpyDtype::kUInt8, "|u1", "uint8", 1, false},
    {NpyDtype::kInt8, "|i1", "int8", 1, false},
    {NpyDtype::kUInt16, "<u2", "uint16", 2, false},
    {NpyDtype::kInt16, "<i2", "int16", 2, false},
    {NpyDtype::kUInt32, "<u4", "uint32", 4, false},
    {NpyDtype::kInt32, "<i4", "int32", 4, false},
    {NpyDtype::kUInt64, "<u8", "uint64", 8, false},
    {NpyDtype::kInt64, "<i8", "int64", 8, false},
    {NpyDtype::kBool, "|b1", "bool", 1, false},
    {NpyDtype::kFloat16, "<f2", "float16", 2, true},
};

const DtypeInfo& Info(NpyDtype dtype) {
  for (const DtypeInfo& info : kDtypes) {
    if (info.dtype == dtype) return info;
  }
  Fail("npy: unknown dtype {}", static_cast<int>(dtype));
}

std::string SupportedDescrs() {
  std::string out;
  for (const DtypeInfo& info : kDtypes) {
    if (!out.empty()) out += ", ";
    out += fmt::format("{} '{}'", info.name, info.descr);
  }
  return out;
}

// ---- The header: a Python dict literal ------------------------------------------------------

struct PyValue {
  enum class Kind { kString, kInt, kBool, kNone, kTuple, kList, kDict };
  Kind kind = Kind::kNone;
  std::string text;  // kString
  uint64_t number = 0;
  bool negative = false;                                 // kInt
  bool flag = false;                                     // kBool
  std::vector<PyValue> items;                            // kTuple, kList
  std::vector<std::pair<std::string, PyValue>> entries;  // kDict (string keys only)
};

// The subset of Python literals numpy writes into headers: strings, integers (with Python 2's
// "L" suffix), True/False/None, tuples, lists and dicts.
class PyLiteralParser {
 public:
  PyLiteralParser(std::string_view text, const std::string& where) : text_(text), where_(where) {}

  PyValue ParseDocument() {
    PyValue value = ParseValue();
    SkipSpace();
    if (pos_ != text_.size()) Malformed("unexpected text after the dictionary");
    return value;
  }

 private:
  [[noreturn]] void Malformed(const std::string& why) const {
    Fail("{}: not a valid npy file: malformed header ({} at character {} of \"{}\")", where_, why,
         pos_, Excerpt());
  }

  std::string Excerpt() const {
    std::string out;
    for (char c : text_.substr(0, 120)) out += (c >= 32 && c < 127) ? c : '?';
    if (text_.size() > 120) out += "...";
    return out;
  }

  void SkipSpace() {
    while (pos_ < text_.size() && (text_[pos_] == ' ' || text_[pos_] == '\t' ||
                                   text_[pos_] == '\n' || text_[pos_] == '\r')) {
      ++pos_;
    }
  }

  bool Consume(char c) {
    SkipSpace();
    if (pos_ < text_.size() && text_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }

  PyValue ParseValue() {
    if (++depth_ > 64) Malformed("nested too deeply");
    SkipSpace();
    if (pos_ >= text_.size()) Malformed("unexpected end");
    PyValue value;
    const char c = text_[pos_];
    if (c == '\'' || c == '"') {
      value.kind = PyValue::Kind::kString;
      value.text = ParseString();
    } else if (c == '(' || c == '[') {
      value.kind = c == '(' ? PyValue::Kind::kTuple : PyValue::Kind::kList;
      ParseSequence(c == '(' ? ')' : ']', value.items);
    } else if (c == '{') {
      value.kind = PyValue::Kind::kDict;
      ParseDict(value.entries);
    } else if (c == '-' || (c >= '0' && c <= '9')) {
      value.kind = PyValue::Kind::kInt;
      ParseInt(value);
    } else if (ConsumeWord("True")) {
      value.kind = PyValue::Kind::kBool;
      value.flag = true;
    } else if (ConsumeWord("False")) {
      value.kind = PyValue::Kind::kBool;
    } else if (ConsumeWord("None")) {
      value.kind = PyValue::Kind::kNone;
    } else {
      Malformed(fmt::format("unexpected '{}'", c));
    }
    --depth_;
    return value;
  }

  bool ConsumeWord(std::string_view word) {
    if (text_.substr(pos_, word.size()) != word) return false;
    pos_ += word.size();
    return true;
  }

  std::string ParseString() {
    const char quote = text_[pos_++];
    std::string out;
    while (pos_ < text_.size() && text_[pos_] != quote) {
      if (text_[pos_] == '\\' && pos_ + 1 < text_.size()) ++pos_;
      out += text_[pos_++];
    }
    if (pos_ >= text_.size()) Malformed("unterminated string");
    ++pos_;
    return out;
  }

  void ParseInt(PyValue& value) {
    if (text_[pos_] == '-') {
      value.negative = true;
      ++pos_;
    }
    const size_t start = pos_;
    while (pos_ < text_.size() && text_[pos_] >= '0' && text_[pos_] <= '9') {
      const uint64_t digit = static_cast<uint64_t>(text_[pos_] - '0');
      if (value.number > (std::numeric_limits<uint64_t>::max() - digit) / 10)
        Malformed("integer too large");
      value.number = value.number * 10 + digit;
      ++pos_;
    }
    if (pos_ == start) Malformed("expected digits");
    if (pos_ < text_.size() && (text_[pos_] == 'L' || text_[pos_] == 'l')) ++pos_;  // Python 2
  }

  void ParseSequence(char close, std::vector<PyValue>& items) {
    ++pos_;
    while (true) {
      if (Consume(close)) return;
      items.push_back(ParseValue());
      if (Consume(close)) return;
      if (!Consume(',')) Malformed(fmt::format("expected ',' or '{}'", close));
    }
  }

  void ParseDict(std::vector<std::pair<std::string, PyValue>>& entries) {
    ++pos_;
    while (true) {
      if (Consume('}')) return;
      SkipSpace();
      if (pos_ >= text_.size() || (text_[pos_] != '\'' && text_[pos_] != '"'))
        Malformed("expected a string key");
      std::string key = ParseString();
      if (!Consume(':')) Malformed("expected ':'");
      entries.emplace_back(std::move(key), ParseValue());
      if (Consume('}')) return;
      if (!Consume(',')) Malformed("expected ',' or '}'");
    }
  }

  std::string_view text_;
  const std::string& where_;
  size_t pos_ = 0;
  int depth_ = 0;
};

NpyDtype ParseDescr(const PyValue& descr, const std::string& where) {
  if (descr.kind == PyValue::Kind::kList) {
    Fail(
        "{}: structured arrays (a dtype with fields) are not supported; save one plain array per "
        "field",
        where);
  }
  if (descr.kind != PyValue::Kind::kString) Fail("{}: the header's 'descr' is not a string", where);
  const std::string& d = descr.text;
  if (d.find('O') != std::string::npos) {
    Fail(
        "{}: object arrays (dtype '{}') are not supported: they hold pickled Python objects, not "
        "numbers",
        where, d);
  }
  if (d.size() < 2) Fail("{}: unsupported dtype '{}' (supported: {})", where, d, SupportedDescrs());
  const char order = d[0];
  std::string_view code = d;
  if (order == '<' || order == '>' || order == '|' || order == '=') code.remove_prefix(1);
  for (const DtypeInfo& info : kDtypes) {
    if (code != std::string_view(info.descr).substr(1)) continue;
    if (order == '>' && info.size > 1) {
      Fail(
          "{}: big-endian data (dtype '{}') is not supported; save it little-endian, e.g. "
          "arr.astype('<{}')",
          where, d, code);
    }
    return info.dtype;
  }
  Fail("{}: unsupported dtype '{}' (supported: {})", where, d, SupportedDescrs());
}

struct Header {
  NpyDtype dtype = NpyDtype::kFloat32;
  std::vector<size_t> shape;
  uint64_t data_offset = 0;
};

Header ParseHeaderDict(std::string_view text, const std::string& where) {
  const PyValue dict = PyLiteralParser(text, where).ParseDocument();
  if (dict.kind != PyValue::Kind::kDict)
    Fail("{}: not a valid npy file: the header is not a dict", where);
  const PyValue* descr = nullptr;
  const PyValue* fortran = nullptr;
  const PyValue* shape = nullptr;
  for (const auto& [key, value] : dict.entries) {
    if (key == "descr") descr = &value;
    if (key == "fortran_order") fortran = &value;
    if (key == "shape") shape = &value;
  }
  for (const auto& [key, value] :
       {std::pair{"descr", descr}, {"fortran_order", fortran}, {"shape", shape}}) {
    if (!value) Fail("{}: not a valid npy file: the header has no '{}'", where, key);
  }
  Header header;
  header.dtype = ParseDescr(*descr, where);
  if (fortran->kind != PyValue::Kind::kBool)
    Fail("{}: not a valid npy file: 'fortran_order' is not True or False", where);
  if (shape->kind != PyValue::Kind::kTuple)
    Fail("{}: not a valid npy file: 'shape' is not a tuple", where);
  for (const PyValue& n : shape->items) {
    if (n.kind != PyValue::Kind::kInt || n.negative)
      Fail("{}: not a valid npy file: 'shape' holds something that is not a size", where);
    if (n.number > std::numeric_limits<size_t>::max())
      Fail("{}: not a valid npy file: a dimension is too large", where);
    header.shape.push_back(static_cast<size_t>(n.number));
  }
  // A Fortran-ordered array of rank < 2 has the same bytes as a C-ordered one.
  size_t non_trivial = 0;
  for (size_t n : header.shape) non_trivial += n > 1 ? 1 : 0;
  if (fortran->flag && non_trivial > 1) {
    Fail(
        "{}: Fortran-order (column-major) arrays are not supported; save "
        "np.ascontiguousarray(arr) instead",
        where);
  }
  return header;
}

// ---- Reading ---------------------------------------------------------------------------------

// Where the bytes of an .npy come from: a file, a zip member or memory. `total` is the size.
class Source {
 public:
  virtual ~Source() = default;
  // Reads up to n bytes; fewer only at the end. Throws Error on a read error.
  virtual size_t Read(void* dst, size_t n) = 0;
  virtual uint64_t total() const = 0;
};

uint32_t LittleEndian(const uint8_t* p, size_t n) {
  uint32_t v = 0;
  for (size_t i = n; i-- > 0;) v = (v << 8) | p[i];
  return v;
}

NpyArray ReadFrom(Source& in, const std::string& where) {
  const uint64_t total = in.total();
  uint8_t prefix[12] = {};
  size_t got = in.Read(prefix, std::min<uint64_t>(total, 8));
  if (got == 0) Fail("{}: not an npy file (it is empty)", where);
  const size_t compare = std::min(got, kMagicSize);
  if (std::memcmp(prefix, kMagic, compare) != 0) {
    if (got >= 4 && std::memcmp(prefix, "PK\x03\x04", 4) == 0)
      Fail("{}: not an npy file (it is a zip archive: an .npz?)", where);
    Fail("{}: not an npy file (it does not start with \\x93NUMPY)", where);
  }
  if (got < 8) Fail("{}: truncated: the file ends inside the npy header ({} bytes)", where, got);
  const int major = prefix[6];
  const int minor = prefix[7];
  if (major < 1 || major > 3 || minor != 0) {
    Fail("{}: not a readable npy file: format version {}.{} (1.0, 2.0 and 3.0 are supported)",
         where, major, minor);
  }
  const size_t length_bytes = major == 1 ? 2 : 4;
  got += in.Read(prefix + 8, length_bytes);
  if (got < 8 + length_bytes)
    Fail("{}: truncated: the file ends inside the npy header ({} bytes)", where, got);
  const uint64_t header_len = LittleEndian(prefix + 8, length_bytes);
  if (header_len > kMaxHeaderBytes)
    Fail("{}: not a valid npy file: its header claims {} bytes", where, header_len);
  const uint64_t data_offset = 8 + length_bytes + header_len;
  if (total < data_offset) {
    Fail("{}: truncated: the header needs {} bytes, the file has {}", where, data_offset, total);
  }
  std::string text(header_len, '\0');
  if (in.Read(text.data(), text.size()) < text.size())
    Fail("{}: truncated: the file ends inside the npy header", where);
  Header header = ParseHeaderDict(text, where);

  NpyArray out;
  out.dtype = header.dtype;
  out.shape = std::move(header.shape);
  out.source = where;
  size_t elements = 0;
  try {
    elements = NpyElementCount(out.shape);
  } catch (const Error&) {
    Fail("{}: not a valid npy file: shape {} is too large", where, NpyShapeText(out.shape));
  }
  const size_t item = NpyItemSize(out.dtype);
  if (elements > std::numeric_limits<size_t>::max() / item)
    Fail("{}: not a valid npy file: shape {} is too large", where, NpyShapeText(out.shape));
  const uint64_t data_bytes = static_cast<uint64_t>(elements) * item;
  if (total - data_offset < data_bytes) {
    Fail("{}: truncated: shape {} of {} needs {} bytes of data, the file holds {}", where,
         NpyShapeText(out.shape), NpyDtypeName(out.dtype), data_bytes, total - data_offset);
  }
  out.bytes.resize(static_cast<size_t>(data_bytes));
  const size_t read = in.Read(out.bytes.data(), out.bytes.size());
  if (read < out.bytes.size()) {
    Fail("{}: truncated: shape {} of {} needs {} bytes of data, only {} could be read", where,
         NpyShapeText(out.shape), NpyDtypeName(out.dtype), data_bytes, read);
  }
  return out;
}

class UniqueFd {
 public:
  explicit UniqueFd(int fd = -1) : fd_(fd) {}
  ~UniqueFd() { Reset(); }
  UniqueFd(const UniqueFd&) = delete;
  UniqueFd& operator=(const UniqueFd&) = delete;
  int get() const { return fd_; }
  void Reset() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  // Closes and reports close's error (which can carry a deferred write error).
  int Close() {
    const int fd = fd_;
    fd_ = -1;
    return fd >= 0 ? ::close(fd) : 0;
  }

 private:
  int fd_;
};

class FileSource : public Source {
 public:
  explicit FileSource(const fs::path& path)
      : path_(path), fd_(::open(path.c_str(), O_RDONLY | O_CLOEXEC)) {
    if (fd_.get() < 0) Fail("{}: cannot be read ({})", path.string(), std::strerror(errno));
    struct stat st {};
    if (::fstat(fd_.get(), &st) != 0)
      Fail("{}: cannot be read ({})", path.string(), std::strerror(errno));
    if (S_ISDIR(st.st_mode)) Fail("{}: cannot be read (it is a directory)", path.string());
    total_ = static_cast<uint64_t>(st.st_size);
  }
  size_t Read(void* dst, size_t n) override {
    size_t done = 0;
    while (done < n) {
      const ssize_t r = ::read(fd_.get(), static_cast<char*>(dst) + done, n - done);
      if (r < 0 && errno == EINTR) continue;
      if (r < 0) Fail("{}: read failed ({})", path_.string(), std::strerror(errno));
      if (r == 0) break;
      done += static_cast<size_t>(r);
    }
    return done;
  }
  uint64_t total() const override { return total_; }

 private:
  fs::path path_;
  UniqueFd fd_;
  uint64_t total_ = 0;
};

class MemorySource : public Source {
 public:
  explicit MemorySource(std::span<const uint8_t> bytes) : bytes_(bytes) {}
  size_t Read(void* dst, size_t n) override {
    n = std::min(n, bytes_.size() - pos_);
    if (n > 0) std::memcpy(dst, bytes_.data() + pos_, n);
    pos_ += n;
    return n;
  }
  uint64_t total() const override { return bytes_.size(); }

 private:
  std::span<const uint8_t> bytes_;
  size_t pos_ = 0;
};

// ---- Writing ---------------------------------------------------------------------------------

// A name next to `path` that no one else uses: ".NAME.tmp-PID-N-RANDOM".
fs::path TempPathFor(const fs::path& path) {
  static std::atomic<uint64_t> counter{0};
  static const uint64_t seed = std::random_device{}();
  const uint64_t n = counter.fetch_add(1);
  return path.parent_path() /
         fmt::format(".{}.tmp-{}-{}-{:x}", path.filename().string(), ::getpid(), n,
                     std::hash<uint64_t>{}(seed ^ (n * 0x9E3779B97F4A7C15ull)));
}

void SyncFile(const fs::path& tmp, const fs::path& final_path) {
  UniqueFd fd(::open(tmp.c_str(), O_RDONLY | O_CLOEXEC));
  if (fd.get() < 0 || ::fsync(fd.get()) != 0)
    Fail("{}: cannot be written (syncing {} failed: {})", final_path.string(), tmp.string(),
         std::strerror(errno));
}

void RenameInto(const fs::path& tmp, const fs::path& final_path) {
  std::error_code error;
  fs::rename(tmp, final_path, error);
  if (error) {
    Fail("{}: cannot be written (renaming {} failed: {})", final_path.string(), tmp.string(),
         error.message());
  }
}

// A file written under a temporary name and renamed over the final one by Commit(); removed when
// the object goes away uncommitted.
class AtomicOutput {
 public:
  explicit AtomicOutput(fs::path path) : path_(std::move(path)) {
    if (path_.filename().empty()) Fail("{}: not a file name", path_.string());
    for (int attempt = 0; attempt < 100; ++attempt) {
      tmp_ = TempPathFor(path_);
      const int fd = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
      if (fd >= 0) {
        fd_ = std::make_unique<UniqueFd>(fd);
        return;
      }
      if (errno != EEXIST) break;
    }
    Fail("{}: cannot be written ({})", path_.string(), std::strerror(errno));
  }
  ~AtomicOutput() {
    if (committed_) return;
    fd_.reset();
    ::unlink(tmp_.c_str());
  }
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  void Write(const void* data, size_t n) {
    const char* p = static_cast<const char*>(data);
    while (n > 0) {
      const ssize_t w = ::write(fd_->get(), p, n);
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) Fail("{}: writing failed ({})", path_.string(), std::strerror(errno));
      p += w;
      n -= static_cast<size_t>(w);
    }
  }

  // Closes (after an fsync when `sync`) and renames the file into place.
  void Commit(bool sync = true) {
    if ((sync && ::fsync(fd_->get()) != 0) || fd_->Close() != 0)
      Fail("{}: writing failed ({})", path_.string(), std::strerror(errno));
    RenameInto(tmp_, path_);
    committed_ = true;
  }

 private:
  fs::path path_;
  fs::path tmp_;
  std::unique_ptr<UniqueFd> fd_;
  bool committed_ = false;
};

std::string HeaderBytes(std::string dict, int major) {
  const size_t prefix = kMagicSize + 2 + (major == 1 ? 2 : 4);
  // As numpy's _wrap_header: at least one space, then '\n', to the next multiple of 64.
  const size_t padding = kAlign - (prefix + dict.size() + 1) % kAlign;
  const uint64_t header_len = dict.size() + padding + 1;
  std::string out(kMagic, kMagicSize);
  out += static_cast<char>(major);
  out += '\0';
  for (size_t i = 0; i < prefix - 8; ++i) out += static_cast<char>((header_len >> (8 * i)) & 0xff);
  out += dict;
  out.append(padding, ' ');
  out += '\n';
  return out;
}

// ---- libzip ----------------------------------------------------------------------------------

struct ZipDiscard {
  void operator()(zip_t* zip) const { zip_discard(zip); }
};
using ZipPtr = std::unique_ptr<zip_t, ZipDiscard>;

struct ZipFileClose {
  void operator()(zip_file_t* file) const { zip_fclose(file); }
};
using ZipFilePtr = std::unique_ptr<zip_file_t, ZipFileClose>;

struct ZipSourceFree {
  void operator()(zip_source_t* source) const { zip_source_free(source); }
};
using ZipSourcePtr = std::unique_ptr<zip_source_t, ZipSourceFree>;

std::string ZipErrorText(int code) {
  zip_error_t error;
  zip_error_init_with_code(&error, code);
  std::string text = zip_error_strerror(&error);
  zip_error_fini(&error);
  return text;
}

class ZipMemberSource : public Source {
 public:
  ZipMemberSource(zip_file_t* file, uint64_t size, std::string where)
      : file_(file), size_(size), where_(std::move(where)) {}
  size_t Read(void* dst, size_t n) override {
    size_t done = 0;
    while (done < n) {
      const zip_int64_t r = zip_fread(file_, static_cast<char*>(dst) + done, n - done);
      if (r < 0) Fail("{}: cannot be read ({})", where_, zip_file_strerror(file_));
      if (r == 0) break;
      done += static_cast<size_t>(r);
    }
    return done;
  }
  uint64_t total() const override { return size_; }

 private:
  zip_file_t* file_;
  uint64_t size_;
  std::string where_;
};

}  // namespace

std::string_view NpyDescr(NpyDtype dtype) { return Info(dtype).descr; }
std::string_view NpyDtypeName(NpyDtype dtype) { return Info(dtype).name; }
size_t NpyItemSize(NpyDtype dtype) { return Info(dtype).size; }
bool NpyIsFloat(NpyDtype dtype) { return Info(dtype).is_float; }

std::string NpyShapeText(const std::vector<size_t>& shape) {
  if (shape.size() == 1) return fmt::format("({},)", shape[0]);
  return fmt::format("({})", fmt::join(shape, ", "));
}

size_t NpyElementCount(const std::vector<size_t>& shape) {
  size_t n = 1;
  for (size_t d : shape) {
    if (d != 0 && n > std::numeric_limits<size_t>::max() / d)
      Fail("npy: shape {} has more elements than fit in memory", NpyShapeText(shape));
    n *= d;
  }
  return n;
}

void NpyArrayView::Check(const std::string& where) const {
  const size_t elements = Elements();
  const size_t item = NpyItemSize(dtype);
  if (elements > std::numeric_limits<size_t>::max() / item || elements * item != size_bytes) {
    Fail("{}: shape {} of {} needs {} values but the data holds {}", where, NpyShapeText(shape),
         NpyDtypeName(dtype), elements, size_bytes / item);
  }
  if (size_bytes > 0 && data == nullptr) Fail("{}: the array has no data", where);
}

void NpyArray::CheckDtype(NpyDtype wanted) const {
  if (dtype != wanted)
    Fail("{}: holds {}, not {}", source, NpyDtypeName(dtype), NpyDtypeName(wanted));
}

namespace {

// Calls f(element as its C++ type) for every element, in order.
template <typename F>
void ForEachElement(const NpyArray& a, F&& f) {
  auto each = [&]<typename T>(T) {
    const size_t n = a.bytes.size() / sizeof(T);
    const uint8_t* p = a.bytes.data();
    for (size_t i = 0; i < n; ++i) {
      T v;
      std::memcpy(&v, p + i * sizeof(T), sizeof(T));
      f(i, v);
    }
  };
  switch (a.dtype) {
    case NpyDtype::kFloat32:
      return each(float{});
    case NpyDtype::kFloat64:
      return each(double{});
    case NpyDtype::kUInt8:
      return each(uint8_t{});
    case NpyDtype::kInt8:
      return each(int8_t{});
    case NpyDtype::kUInt16:
      return each(uint16_t{});
    case NpyDtype::kInt16:
      return each(int16_t{});
    case NpyDtype::kUInt32:
      return each(uint32_t{});
    case NpyDtype::kInt32:
      return each(int32_t{});
    case NpyDtype::kUInt64:
      return each(uint64_t{});
    case NpyDtype::kInt64:
      return each(int64_t{});
    case NpyDtype::kBool:
      return each(uint8_t{});
    case NpyDtype::kFloat16:
      // Widened to float (exactly) so that callers see a floating-point element.
      for (size_t i = 0; i < a.bytes.size() / 2; ++i) {
        Float16 h;
        std::memcpy(&h.bits, a.bytes.data() + 2 * i, 2);
        f(i, HalfToFloat(h));
      }
      return;
  }
}

}  // namespace

std::vector<float> NpyArray::AsFloat() const {
  std::vector<float> out(Elements());
  ForEachElement(*this, [&](size_t i, auto v) { out[i] = static_cast<float>(v); });
  return out;
}

std::vector<double> NpyArray::AsDouble() const {
  std::vector<double> out(Elements());
  ForEachElement(*this, [&](size_t i, auto v) { out[i] = static_cast<double>(v); });
  return out;
}

std::vector<int64_t> NpyArray::AsInt64() const {
  std::vector<int64_t> out(Elements());
  ForEachElement(*this, [&](size_t i, auto v) {
    using T = decltype(v);
    if constexpr (std::is_floating_point_v<T>) {
      // 2^63 is exactly representable; every whole float below it fits in int64.
      if (!std::isfinite(v) || v != std::floor(v) || v < -9223372036854775808.0 ||
          v >= 9223372036854775808.0) {
        Fail("{}: element {} is {}, not a whole number (label maps hold integer ids)", source, i,
             static_cast<double>(v));
      }
      out[i] = static_cast<int64_t>(v);
    } else if constexpr (std::is_same_v<T, uint64_t>) {
      if (v > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()))
        Fail("{}: element {} is {}, beyond int64", source, i, v);
      out[i] = static_cast<int64_t>(v);
    } else {
      out[i] = static_cast<int64_t>(v);
    }
  });
  return out;
}

std::string NpyHeader(const NpyArrayView& array) {
  std::string dict = fmt::format("{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}",
                                 NpyDescr(array.dtype), NpyShapeText(array.shape));
  // numpy 1.24 leaves room for the first axis to grow to 21 digits in place.
  if (!array.shape.empty()) {
    const size_t digits = fmt::formatted_size("{}", array.shape[0]);
    if (digits < kGrowthAxisMaxDigits) dict.append(kGrowthAxisMaxDigits - digits, ' ');
  }
  // As numpy: format 1.0 unless the header length does not fit its 16 bits.
  std::string v1 = HeaderBytes(dict, 1);
  if (v1.size() - 10 <= std::numeric_limits<uint16_t>::max()) return v1;
  return HeaderBytes(std::move(dict), 2);
}

void WriteNpy(const std::filesystem::path& path, const NpyArrayView& array, bool sync) {
  array.Check(path.string());
  const std::string header = NpyHeader(array);
  AtomicOutput out(path);
  out.Write(header.data(), header.size());
  out.Write(array.data, array.size_bytes);
  out.Commit(sync);
}

NpyArray ReadNpy(const std::filesystem::path& path) {
  FileSource in(path);
  return ReadFrom(in, path.string());
}

NpyArray ParseNpy(std::span<const uint8_t> file_bytes, const std::string& where) {
  MemorySource in(file_bytes);
  return ReadFrom(in, where);
}

namespace {

// The .npy headers of `arrays`, after checking their names and sizes (`where` names the archive).
std::vector<std::string> NpzHeaders(
    const std::string& where, const std::vector<std::pair<std::string, NpyArrayView>>& arrays) {
  std::set<std::string> names;
  std::vector<std::string> headers;
  headers.reserve(arrays.size());
  for (const auto& [name, array] : arrays) {
    if (name.empty()) Fail("{}: an array name is empty", where);
    if (name.find('\0') != std::string::npos)
      Fail("{}: array name \"{}\" holds a NUL", where, name);
    if (!names.insert(name).second) Fail("{}: two arrays are named \"{}\"", where, name);
    array.Check(fmt::format("{}: array \"{}\"", where, name));
    headers.push_back(NpyHeader(array));
  }
  return headers;
}

// Adds NAME.npy members to an open archive. The fragments (header, then data) are read by
// zip_close: `headers` and `fragments` must stay until then.
void AddNpzMembers(zip_t* zip, const std::string& where,
                   const std::vector<std::pair<std::string, NpyArrayView>>& arrays,
                   std::vector<std::string>& headers,
                   std::vector<std::array<zip_buffer_fragment_t, 2>>& fragments, bool compress) {
  fragments.resize(arrays.size());
  for (size_t i = 0; i < arrays.size(); ++i) {
    const auto& [name, array] = arrays[i];
    fragments[i][0] = {reinterpret_cast<zip_uint8_t*>(headers[i].data()), headers[i].size()};
    fragments[i][1] = {static_cast<zip_uint8_t*>(const_cast<void*>(array.data)), array.size_bytes};
    const zip_uint64_t count = array.size_bytes > 0 ? 2 : 1;
    ZipSourcePtr source(zip_source_buffer_fragment(zip, fragments[i].data(), count, 0));
    if (!source) Fail("{}: cannot add \"{}\" ({})", where, name, zip_strerror(zip));
    const std::string member = name + ".npy";
    const zip_int64_t index = zip_file_add(zip, member.c_str(), source.get(), ZIP_FL_ENC_UTF_8);
    if (index < 0) Fail("{}: cannot add \"{}\" ({})", where, member, zip_strerror(zip));
    source.release();  // the archive owns it now
    const zip_uint64_t idx = static_cast<zip_uint64_t>(index);
    if (zip_set_file_compression(zip, idx, compress ? ZIP_CM_DEFLATE : ZIP_CM_STORE, 0) != 0)
      Fail("{}: cannot set the compression of \"{}\" ({})", where, member, zip_strerror(zip));
  }
}

constexpr char kEmptyZip[22] = {'P', 'K', 5, 6};

}  // namespace

void WriteNpz(const std::filesystem::path& path,
              const std::vector<std::pair<std::string, NpyArrayView>>& arrays, bool compress,
              bool sync) {
  std::vector<std::string> headers = NpzHeaders(path.string(), arrays);
  if (arrays.empty()) {
    // libzip writes no file for an archive without members; numpy writes the bare end record.
    AtomicOutput out(path);
    out.Write(kEmptyZip, sizeof(kEmptyZip));
    out.Commit(sync);
    return;
  }
  if (path.filename().empty()) Fail("{}: not a file name", path.string());

  const fs::path tmp = TempPathFor(path);
  struct RemoveTmp {
    const fs::path& tmp;
    bool keep = false;
    ~RemoveTmp() {
      if (!keep) ::unlink(tmp.c_str());
    }
  } remove_tmp{tmp};

  int code = 0;
  ZipPtr zip(zip_open(tmp.c_str(), ZIP_CREATE | ZIP_EXCL, &code));
  if (!zip) Fail("{}: cannot be written ({})", path.string(), ZipErrorText(code));
  std::vector<std::array<zip_buffer_fragment_t, 2>> fragments;
  AddNpzMembers(zip.get(), path.string(), arrays, headers, fragments, compress);
  if (zip_close(zip.get()) != 0)
    Fail("{}: cannot be written ({})", path.string(), zip_strerror(zip.get()));
  zip.release();  // closed
  if (sync) SyncFile(tmp, path);
  RenameInto(tmp, path);
  remove_tmp.keep = true;
}

std::string EncodeNpy(const NpyArrayView& array) {
  array.Check("npy");
  std::string out = NpyHeader(array);
  out.append(static_cast<const char*>(array.data), array.size_bytes);
  return out;
}

std::string EncodeNpz(const std::vector<std::pair<std::string, NpyArrayView>>& arrays,
                      bool compress) {
  const std::string where = "npz";
  std::vector<std::string> headers = NpzHeaders(where, arrays);
  if (arrays.empty()) return std::string(kEmptyZip, sizeof(kEmptyZip));
  zip_error_t error;
  zip_error_init(&error);
  zip_source_t* buffer = zip_source_buffer_create(nullptr, 0, 0, &error);
  if (!buffer) {
    const std::string text = zip_error_strerror(&error);
    zip_error_fini(&error);
    Fail("npz: cannot make an archive in memory ({})", text);
  }
  ZipSourcePtr keep(buffer);
  zip_source_keep(buffer);  // the archive takes one reference, `keep` holds the other
  ZipPtr zip(zip_open_from_source(buffer, ZIP_TRUNCATE, &error));
  if (!zip) {
    const std::string text = zip_error_strerror(&error);
    zip_error_fini(&error);
    Fail("npz: cannot make an archive in memory ({})", text);
  }
  zip_error_fini(&error);
  std::vector<std::array<zip_buffer_fragment_t, 2>> fragments;
  AddNpzMembers(zip.get(), where, arrays, headers, fragments, compress);
  if (zip_close(zip.get()) != 0) Fail("npz: cannot be written ({})", zip_strerror(zip.get()));
  zip.release();  // closed
  zip_stat_t st;
  zip_stat_init(&st);
  if (zip_source_stat(buffer, &st) != 0 || !(st.valid & ZIP_STAT_SIZE) ||
      zip_source_open(buffer) != 0) {
    Fail("npz: cannot read back the archive made in memory");
  }
  std::string out(static_cast<size_t>(st.size), '\0');
  const zip_int64_t n = zip_source_read(buffer, out.data(), st.size);
  zip_source_close(buffer);
  if (n < 0 || static_cast<zip_uint64_t>(n) != st.size)
    Fail("npz: cannot read back the archive made in memory");
  return out;
}

std::map<std::string, NpyArray> ReadNpz(const std::filesystem::path& path) {
  const std::string where = path.string();
  {
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0)
      Fail("{}: cannot be read ({})", where, std::strerror(errno));
    if (S_ISDIR(st.st_mode)) Fail("{}: cannot be read (it is a directory)", where);
  }
  int code = 0;
  ZipPtr zip(zip_open(path.c_str(), ZIP_RDONLY, &code));
  if (!zip) {
    if (code == ZIP_ER_NOZIP) Fail("{}: not an npz file (not a zip archive)", where);
    Fail("{}: cannot be read as an npz file ({})", where, ZipErrorText(code));
  }
  std::map<std::string, NpyArray> out;
  const zip_int64_t entries = zip_get_num_entries(zip.get(), 0);
  for (zip_int64_t i = 0; i < entries; ++i) {
    const zip_uint64_t index = static_cast<zip_uint64_t>(i);
    zip_stat_t st;
    zip_stat_init(&st);
    if (zip_stat_index(zip.get(), index, 0, &st) != 0 || !(st.valid & ZIP_STAT_NAME) ||
        !(st.valid & ZIP_STAT_SIZE)) {
      Fail("{}: member {} cannot be read ({})", where, i, zip_strerror(zip.get()));
    }
    std::string name = st.name;
    if (!name.empty() && name.back() == '/') continue;  // a directory entry
    const std::string member_where = fmt::format("{}:{}", where, name);
    ZipFilePtr file(zip_fopen_index(zip.get(), index, 0));
    if (!file) Fail("{}: cannot be read ({})", member_where, zip_strerror(zip.get()));
    ZipMemberSource source(file.get(), st.size, member_where);
    NpyArray array = ReadFrom(source, member_where);
    if (name.size() > 4 && name.ends_with(".npy")) name.resize(name.size() - 4);
    array.source = fmt::format("{}:{}", where, name);
    if (!out.emplace(name, std::move(array)).second)
      Fail("{}: two members are named \"{}\"", where, name);
  }
  return out;
}

}  // namespace geolift
