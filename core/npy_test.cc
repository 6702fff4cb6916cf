#include "core/npy.h"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "core/error.h"
#include "core/process.h"

namespace geolift {
namespace {

namespace fs = std::filesystem;

class TempDir {
 public:
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "geolift-npy-XXXXXX").string();
    if (!::mkdtemp(pattern.data())) throw std::runtime_error("mkdtemp failed");
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  fs::path operator/(const std::string& name) const { return path_ / name; }
  const fs::path& path() const { return path_; }
  // Every entry of the directory, sorted.
  std::vector<std::string> Entries() const {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(path_)) out.push_back(e.path().filename().string());
    std::sort(out.begin(), out.end());
    return out;
  }

 private:
  fs::path path_;
};

std::string ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void WriteBytes(const fs::path& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

#define EXPECT_CONTAINS(text, part) \
  EXPECT_NE(std::string(text).find(part), std::string::npos) << "'" << (text) << "'"

// Deterministic sample values; the Python cross-check computes the same ones.
template <typename T>
std::vector<T> Sample(size_t n) {
  std::vector<T> out(n);
  for (size_t i = 0; i < n; ++i) {
    const int64_t k = static_cast<int64_t>(i);
    if constexpr (std::is_floating_point_v<T>) {
      out[i] = static_cast<T>((k - 3) * 0.25);
    } else if constexpr (std::is_same_v<T, bool>) {
      out[i] = k % 3 == 0;
    } else if constexpr (std::is_signed_v<T>) {
      out[i] = static_cast<T>(k - 3);
    } else {
      out[i] = static_cast<T>(k * 3);
    }
  }
  return out;
}

const std::vector<std::vector<size_t>> kShapes = {{5}, {2, 3}, {2, 3, 3}, {}, {0, 4}};

// The 1-byte-per-bool copy that NpyArrayView needs (std::vector<bool> has no data()).
template <typename T>
using Storage = std::conditional_t<std::is_same_v<T, bool>, uint8_t, T>;

template <typename T>
std::vector<Storage<T>> SampleStorage(size_t n) {
  const std::vector<T> values = Sample<T>(n);
  return std::vector<Storage<T>>(values.begin(), values.end());
}

template <typename T>
NpyArrayView ViewOf(const std::vector<Storage<T>>& values, std::vector<size_t> shape) {
  return NpyArrayView(NpyDtypeOf<T>(), std::move(shape), values.data(),
                      values.size() * sizeof(Storage<T>));
}

template <typename T>
void ExpectRoundTrip(const TempDir& dir) {
  for (size_t s = 0; s < kShapes.size(); ++s) {
    const std::vector<size_t>& shape = kShapes[s];
    const auto values = SampleStorage<T>(NpyElementCount(shape));
    const fs::path path = dir / fmt::format("{}_{}.npy", NpyDtypeName(NpyDtypeOf<T>()), s);
    WriteNpy(path, ViewOf<T>(values, shape));
    const NpyArray a = ReadNpy(path);
    EXPECT_EQ(a.dtype, NpyDtypeOf<T>()) << path;
    EXPECT_EQ(a.shape, shape) << path;
    ASSERT_EQ(a.Elements(), values.size()) << path;
    const auto stored = a.Values<T>();
    for (size_t i = 0; i < values.size(); ++i)
      EXPECT_EQ(static_cast<Storage<T>>(stored[i]), values[i]) << path << " [" << i << "]";
    EXPECT_EQ(ReadBytes(path).size() % 64, (values.size() * sizeof(T)) % 64)
        << "the data starts at a multiple of 64 bytes";
    EXPECT_EQ(a.source, path.string());
  }
}

TEST(Npy, EveryDtypeAndRankRoundTrips) {
  TempDir dir;
  ExpectRoundTrip<float>(dir);
  ExpectRoundTrip<double>(dir);
  ExpectRoundTrip<uint8_t>(dir);
  ExpectRoundTrip<int8_t>(dir);
  ExpectRoundTrip<uint16_t>(dir);
  ExpectRoundTrip<int16_t>(dir);
  ExpectRoundTrip<uint32_t>(dir);
  ExpectRoundTrip<int32_t>(dir);
  ExpectRoundTrip<uint64_t>(dir);
  ExpectRoundTrip<int64_t>(dir);
  ExpectRoundTrip<bool>(dir);
  for (const std::string& name : dir.Entries())
    EXPECT_EQ(name.find(".tmp"), std::string::npos) << "left behind: " << name;
}

TEST(Npy, DescrsAreNumpys) {
  EXPECT_EQ(NpyDescr(NpyDtype::kFloat32), "<f4");
  EXPECT_EQ(NpyDescr(NpyDtype::kFloat64), "<f8");
  EXPECT_EQ(NpyDescr(NpyDtype::kUInt8), "|u1");
  EXPECT_EQ(NpyDescr(NpyDtype::kInt32), "<i4");
  EXPECT_EQ(NpyDescr(NpyDtype::kInt64), "<i8");
  EXPECT_EQ(NpyDescr(NpyDtype::kUInt16), "<u2");
  EXPECT_EQ(NpyShapeText({2, 3}), "(2, 3)");
  EXPECT_EQ(NpyShapeText({5}), "(5,)");
  EXPECT_EQ(NpyShapeText({}), "()");
}

TEST(Npy, HeaderIsByteForByteNumpys) {
  TempDir dir;
  const std::vector<float> values = {0, 1, 2, 3, 4, 5};
  WriteNpy(dir / "a.npy", values, {2, 3});
  const std::string bytes = ReadBytes(dir / "a.npy");
  const std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }";
  std::string expected = std::string("\x93NUMPY\x01\x00", 8) + std::string("\x76\x00", 2) + dict;
  expected.append(128 - 1 - expected.size(), ' ');
  expected += '\n';
  ASSERT_EQ(bytes.size(), 128u + 6 * 4);
  EXPECT_EQ(bytes.substr(0, 128), expected);
  float third;
  std::memcpy(&third, bytes.data() + 128 + 2 * 4, 4);
  EXPECT_EQ(third, 2.0f) << "little-endian C-order data right after the header";
  EXPECT_EQ(NpyHeader(NpyArrayView(values, {2, 3})), expected);
}

TEST(Npy, HugeHeadersUseVersion2) {
  TempDir dir;
  const std::vector<size_t> shape(22000, 1);  // "(1, 1, ...)": a dict beyond 65535 bytes
  const std::vector<int32_t> values = {42};
  WriteNpy(dir / "v2.npy", values, shape);
  const std::string bytes = ReadBytes(dir / "v2.npy");
  EXPECT_EQ(bytes[6], '\x02');
  EXPECT_EQ((bytes.size() - 4) % 64, 0u);
  const NpyArray a = ReadNpy(dir / "v2.npy");
  EXPECT_EQ(a.shape, shape);
  EXPECT_EQ(a.AsInt64(), std::vector<int64_t>{42});
}

std::string Hand(int major, const std::string& dict, const std::string& data) {
  std::string out("\x93NUMPY", 6);
  out += static_cast<char>(major);
  out += '\0';
  const size_t len = dict.size() + 1;
  out += static_cast<char>(len & 0xff);
  out += static_cast<char>((len >> 8) & 0xff);
  if (major > 1) out += std::string(2, '\0');
  return out + dict + "\n" + data;
}

std::string ReadError(const TempDir& dir, const std::string& bytes) {
  WriteBytes(dir / "bad.npy", bytes);
  return ErrorOf([&] { ReadNpy(dir / "bad.npy"); });
}

TEST(Npy, OtherWritersHeadersAreRead) {
  TempDir dir;
  const std::string four(reinterpret_cast<const char*>(std::vector<float>{1, 2, 3, 4}.data()), 16);
  // Python 2 numpy: 'L' suffixes and 16-byte alignment; version 3 (utf-8); keys in another order;
  // a rank-1 Fortran array is also C-ordered.
  for (const auto& [major, dict] : std::vector<std::pair<int, std::string>>{
           {1, "{'descr': '<f4', 'fortran_order': False, 'shape': (2L, 2L), }"},
           {3, "{\"shape\": (4,), \"fortran_order\": True, \"descr\": \"<f4\"}"},
           {2, "{'descr': '=f4', 'fortran_order': False, 'shape': (1, 4, 1), }"}}) {
    WriteBytes(dir / "h.npy", Hand(major, dict, four));
    const NpyArray a = ReadNpy(dir / "h.npy");
    EXPECT_EQ(a.AsFloat(), (std::vector<float>{1, 2, 3, 4})) << dict;
  }
}

TEST(Npy, BadFilesAreRefusedWithFileAndReason) {
  TempDir dir;
  const std::string path = (dir / "bad.npy").string();
  const std::string six(24, '\0');
  auto expect = [&](const std::string& bytes, const std::string& reason) {
    const std::string e = ReadError(dir, bytes);
    EXPECT_CONTAINS(e, path);
    EXPECT_CONTAINS(e, reason);
  };
  expect("", "not an npy file (it is empty)");
  expect("x,y\n1,2\n", "not an npy file");
  expect(std::string("PK\x03\x04rest", 8), "zip archive");
  expect(std::string("\x93NUM", 4), "truncated");
  expect(std::string("\x93NUMPY\x01\x00\x76", 9), "truncated");
  expect(Hand(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }", six).substr(0, 40),
         "truncated");
  expect(Hand(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }", six.substr(0, 20)),
         "truncated: shape (2, 3) of float32 needs 24 bytes of data, the file holds 20");
  expect(Hand(1, "{'descr': '>f4', 'fortran_order': False, 'shape': (2, 3), }", six), "big-endian");
  expect(Hand(1, "{'descr': '<c8', 'fortran_order': False, 'shape': (3,), }", six),
         "unsupported dtype '<c8'");
  expect(Hand(1, "{'descr': '<U2', 'fortran_order': False, 'shape': (3,), }", six),
         "unsupported dtype '<U2'");
  expect(Hand(1, "{'descr': '<m8', 'fortran_order': False, 'shape': (3,), }", six),
         "unsupported dtype '<m8'");  // (float16 '<f2' is read: core/float16_test.cc)
  expect(Hand(1, "{'descr': '<f4', 'fortran_order': True, 'shape': (2, 3), }", six),
         "Fortran-order");
  expect(Hand(1, "{'descr': '|O', 'fortran_order': False, 'shape': (3,), }", six), "object arrays");
  expect(Hand(1, "{'descr': [('x', '<f4'), ('y', '<f4')], 'fortran_order': False, 'shape': (3,), }",
              six),
         "structured arrays");
  expect(Hand(1, "{'descr': '<f4', 'shape': (3,), }", six), "no 'fortran_order'");
  expect(Hand(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (-3,), }", six), "not a size");
  expect(Hand(1, "{'descr': '<f4', 'fortran_order': False, 'shape': (3,) ", six), "malformed");
  expect(Hand(4, "{}", six), "format version 4.0");
  const std::string missing = ErrorOf([&] { ReadNpy(dir / "missing.npy"); });
  EXPECT_CONTAINS(missing, "missing.npy: cannot be read (No such file");
}

TEST(Npy, AccessorsConvert) {
  TempDir dir;
  WriteNpy(dir / "u16.npy", std::vector<uint16_t>{0, 1000, 65535}, {3});
  const NpyArray u16 = ReadNpy(dir / "u16.npy");
  EXPECT_EQ(u16.AsFloat(), (std::vector<float>{0, 1000, 65535}));
  EXPECT_EQ(u16.AsDouble(), (std::vector<double>{0, 1000, 65535}));
  EXPECT_EQ(u16.AsInt64(), (std::vector<int64_t>{0, 1000, 65535}));
  EXPECT_CONTAINS(ErrorOf([&] { u16.Values<float>(); }), "holds uint16, not float32");

  WriteNpy(dir / "f.npy", std::vector<double>{-2, 0, 7}, {3});
  EXPECT_EQ(ReadNpy(dir / "f.npy").AsInt64(), (std::vector<int64_t>{-2, 0, 7}));
  WriteNpy(dir / "g.npy", std::vector<float>{1, 2.5f}, {2});
  const std::string e = ErrorOf([&] { ReadNpy(dir / "g.npy").AsInt64(); });
  EXPECT_CONTAINS(e, "g.npy: element 1 is 2.5, not a whole number");
  WriteNpy(dir / "n.npy", std::vector<float>{NAN}, {1});
  EXPECT_CONTAINS(ErrorOf([&] { ReadNpy(dir / "n.npy").AsInt64(); }), "not a whole number");
  WriteNpy(dir / "i.npy", std::vector<int64_t>{int64_t{1} << 40}, {1});
  EXPECT_EQ(ReadNpy(dir / "i.npy").AsDouble()[0], 1099511627776.0);
}

TEST(Npy, WritesAreAtomic) {
  TempDir dir;
  const std::vector<float> five = {1, 2, 3, 4, 5};
  WriteNpy(dir / "a.npy", five, {5});
  const std::string before = ReadBytes(dir / "a.npy");
  // The shape does not match the data: refused before anything is written, the old file stays.
  const std::string e = ErrorOf([&] { WriteNpy(dir / "a.npy", five, {2, 3}); });
  EXPECT_CONTAINS(e, "a.npy: shape (2, 3) of float32 needs 6 values but the data holds 5");
  EXPECT_EQ(ReadBytes(dir / "a.npy"), before);
  // Overwriting replaces the whole file.
  WriteNpy(dir / "a.npy", std::vector<float>{9}, {1});
  EXPECT_EQ(ReadNpy(dir / "a.npy").AsFloat(), std::vector<float>{9});
  EXPECT_EQ(dir.Entries(), std::vector<std::string>{"a.npy"}) << "no temporary file is left";
  EXPECT_CONTAINS(ErrorOf([&] { WriteNpy(dir / "no" / "such" / "b.npy", five, {5}); }),
                  "b.npy: cannot be written");
}

TEST(Npz, StoredAndCompressedRoundTrip) {
  TempDir dir;
  std::vector<float> depth(200 * 300);
  for (size_t i = 0; i < depth.size(); ++i) depth[i] = static_cast<float>(i % 300) * 0.5f;
  const std::vector<uint8_t> labels(200 * 300 * 1, 3);
  const std::vector<int64_t> ids = {-1, 5, 1 << 30};
  const std::vector<double> none;
  const std::vector<std::pair<std::string, NpyArrayView>> arrays = {
      {"depth", NpyArrayView(depth, {200, 300})},
      {"labels", NpyArrayView(labels, {200, 300})},
      {"ids", NpyArrayView(ids, {3})},
      {"empty", NpyArrayView(none, {0})}};
  for (bool compress : {false, true}) {
    const fs::path path = dir / (compress ? "c.npz" : "s.npz");
    WriteNpz(path, arrays, compress);
    const auto read = ReadNpz(path);
    ASSERT_EQ(read.size(), 4u);
    EXPECT_EQ(read.at("depth").shape, (std::vector<size_t>{200, 300}));
    EXPECT_EQ(read.at("depth").AsFloat(), depth);
    EXPECT_EQ(read.at("labels").dtype, NpyDtype::kUInt8);
    const auto l = read.at("labels").Values<uint8_t>();
    EXPECT_TRUE(std::equal(l.begin(), l.end(), labels.begin(), labels.end()));
    EXPECT_EQ(read.at("ids").AsInt64(), ids);
    EXPECT_EQ(read.at("empty").Elements(), 0u);
    EXPECT_EQ(read.at("ids").source, path.string() + ":ids");
  }
  const auto stored = fs::file_size(dir / "s.npz");
  const auto compressed = fs::file_size(dir / "c.npz");
  EXPECT_GT(stored, 200u * 300 * 5);
  EXPECT_LT(compressed * 10, stored) << "compressed " << compressed << ", stored " << stored;
  EXPECT_EQ(dir.Entries(), (std::vector<std::string>{"c.npz", "s.npz"}));
}

TEST(Npz, EmptyArchivesAndBadInput) {
  TempDir dir;
  WriteNpz(dir / "none.npz", {}, true);
  EXPECT_EQ(fs::file_size(dir / "none.npz"), 22u);
  EXPECT_TRUE(ReadNpz(dir / "none.npz").empty());

  const std::vector<float> one = {1};
  EXPECT_CONTAINS(ErrorOf([&] {
                    WriteNpz(dir / "dup.npz",
                             {{"a", NpyArrayView(one, {1})}, {"a", NpyArrayView(one, {1})}}, false);
                  }),
                  "two arrays are named \"a\"");
  EXPECT_CONTAINS(ErrorOf([&] {
                    WriteNpz(dir / "e.npz", {{"", NpyArrayView(one, {1})}}, false);
                  }),
                  "empty");
  EXPECT_CONTAINS(ErrorOf([&] {
                    WriteNpz(dir / "m.npz", {{"x", NpyArrayView(one, {2})}}, false);
                  }),
                  "array \"x\": shape (2,) of float32 needs 2 values but the data holds 1");
  EXPECT_FALSE(fs::exists(dir / "dup.npz"));

  WriteBytes(dir / "text.npz", "not a zip file at all");
  EXPECT_CONTAINS(ErrorOf([&] { ReadNpz(dir / "text.npz"); }), "text.npz: not an npz file");
  EXPECT_CONTAINS(ErrorOf([&] { ReadNpz(dir / "missing.npz"); }), "missing.npz: cannot be read");

  // A member cut short: the zip is fine, the npy inside is not.
  WriteNpz(dir / "ok.npz", {{"x", NpyArrayView(one, {1})}}, false);
  std::string bytes = ReadBytes(dir / "ok.npz");
  const size_t at = bytes.find("'shape': (1,)");
  ASSERT_NE(at, std::string::npos);
  bytes[at + 10] = '9';  // (9,): the data no longer fits the header; the CRC catches it first
  WriteBytes(dir / "bad.npz", bytes);
  const std::string e = ErrorOf([&] { ReadNpz(dir / "bad.npz"); });
  EXPECT_CONTAINS(e, "bad.npz:x.npy");
}

// numpy itself (Debian's python3-numpy, which scripts/install-deps.sh installs) loads what we write
// and writes what we read.
TEST(Npy, NumpyReadsOurFilesAndWeReadNumpys) {
  const fs::path python = "/usr/bin/python3";
  ASSERT_TRUE(fs::exists(python)) << "/usr/bin/python3 is missing: run scripts/install-deps.sh";
  TempDir dir;
  auto write_all = [&]<typename T>(T) {
    for (size_t s = 0; s < kShapes.size(); ++s) {
      const auto values = SampleStorage<T>(NpyElementCount(kShapes[s]));
      WriteNpy(dir / fmt::format("{}_{}.npy", NpyDtypeName(NpyDtypeOf<T>()), s),
               ViewOf<T>(values, kShapes[s]));
    }
  };
  write_all(float{});
  write_all(double{});
  write_all(uint8_t{});
  write_all(int8_t{});
  write_all(uint16_t{});
  write_all(int16_t{});
  write_all(uint32_t{});
  write_all(int32_t{});
  write_all(uint64_t{});
  write_all(int64_t{});
  write_all(bool{});
  const auto f = SampleStorage<float>(6);
  const auto u = SampleStorage<uint16_t>(4);
  for (bool compress : {false, true}) {
    WriteNpz(dir / (compress ? "ours_c.npz" : "ours_s.npz"),
             {{"depth", NpyArrayView(f, {2, 3})}, {"ids", NpyArrayView(u, {4})}}, compress);
  }

  const std::string script = R"py(
import io, sys, zipfile
import numpy as np
d = sys.argv[1]
bad = []
shapes = [(5,), (2, 3), (2, 3, 3), (), (0, 4)]
def sample(dtype, n):
    k = np.arange(n, dtype=np.int64)
    if dtype.kind == 'f': return ((k - 3) * 0.25).astype(dtype)
    if dtype.kind == 'b': return (k % 3 == 0)
    if dtype.kind == 'i': return (k - 3).astype(dtype)
    return (k * 3).astype(dtype)
for name in ['float32', 'float64', 'uint8', 'int8', 'uint16', 'int16', 'uint32', 'int32',
             'uint64', 'int64', 'bool']:
    dtype = np.dtype(name)
    for s, shape in enumerate(shapes):
        path = '%s/%s_%d.npy' % (d, name, s)
        a = np.load(path)
        want = sample(dtype, int(np.prod(shape))).reshape(shape)
        if a.dtype != dtype or a.shape != shape or not np.array_equal(a, want):
            bad.append('%s: %s %s %r' % (path, a.dtype, a.shape, a))
        buf = io.BytesIO()
        np.save(buf, want)
        if buf.getvalue() != open(path, 'rb').read():
            bad.append('%s: bytes differ from np.save' % path)
for name, method in [('ours_s.npz', zipfile.ZIP_STORED), ('ours_c.npz', zipfile.ZIP_DEFLATED)]:
    z = np.load('%s/%s' % (d, name))
    if sorted(z.files) != ['depth', 'ids']: bad.append('%s: %s' % (name, z.files))
    if not np.array_equal(z['depth'], sample(np.dtype('float32'), 6).reshape(2, 3)):
        bad.append('%s: depth %r' % (name, z['depth']))
    if z['ids'].dtype != np.uint16 or list(z['ids']) != [0, 3, 6, 9]:
        bad.append('%s: ids %r' % (name, z['ids']))
    for info in zipfile.ZipFile('%s/%s' % (d, name)).infolist():
        if info.compress_type != method: bad.append('%s: %s compress_type %d' % (name, info.filename, info.compress_type))
# What we read back: numpy's own files.
depth = (np.arange(12, dtype=np.float32) * 0.5).reshape(3, 4)
np.save(d + '/np_depth.npy', depth)
np.save(d + '/np_labels.npy', np.array([[0, 1], [5, 255]], dtype=np.uint8))
np.save(d + '/np_i64.npy', np.array([-7, 1 << 40], dtype=np.int64))
np.savez(d + '/np_s.npz', depth=depth, labels=np.arange(6, dtype=np.int32).reshape(2, 3))
np.savez_compressed(d + '/np_c.npz', depth=depth, rgb=np.zeros((4, 5, 3), np.uint8))
np.save(d + '/np_fortran.npy', np.asfortranarray(depth))
np.save(d + '/np_big.npy', depth.astype('>f4'))
np.save(d + '/np_object.npy', np.array([{'a': 1}, None], dtype=object), allow_pickle=True)
np.save(d + '/np_unicode.npy', np.array(['ab', 'c']))
print('\n'.join(bad) if bad else 'ok')
sys.exit(1 if bad else 0)
)py";
  RunOptions options;
  options.split_stderr = true;
  const RunResult r =
      RunProcess({python.string(), "-I", "-c", script, dir.path().string()}, options);
  ASSERT_EQ(r.exit_code, 0) << "numpy (python3-numpy, scripts/install-deps.sh) disagrees:\n"
                            << r.output << r.error_output;
  EXPECT_EQ(r.output, "ok\n");

  std::vector<float> depth(12);
  for (size_t i = 0; i < depth.size(); ++i) depth[i] = static_cast<float>(i) * 0.5f;
  const NpyArray d = ReadNpy(dir / "np_depth.npy");
  EXPECT_EQ(d.dtype, NpyDtype::kFloat32);
  EXPECT_EQ(d.shape, (std::vector<size_t>{3, 4}));
  EXPECT_EQ(d.AsFloat(), depth);
  EXPECT_EQ(ReadNpy(dir / "np_labels.npy").AsInt64(), (std::vector<int64_t>{0, 1, 5, 255}));
  EXPECT_EQ(ReadNpy(dir / "np_i64.npy").AsInt64(), (std::vector<int64_t>{-7, int64_t{1} << 40}));
  const auto s = ReadNpz(dir / "np_s.npz");
  EXPECT_EQ(s.at("depth").AsFloat(), depth);
  EXPECT_EQ(s.at("labels").dtype, NpyDtype::kInt32);
  EXPECT_EQ(s.at("labels").AsInt64(), (std::vector<int64_t>{0, 1, 2, 3, 4, 5}));
  const auto c = ReadNpz(dir / "np_c.npz");
  EXPECT_EQ(c.at("depth").AsFloat(), depth);
  EXPECT_EQ(c.at("rgb").shape, (std::vector<size_t>{4, 5, 3}));
  EXPECT_CONTAINS(ErrorOf([&] { ReadNpy(dir / "np_fortran.npy"); }), "Fortran-order");
  EXPECT_CONTAINS(ErrorOf([&] { ReadNpy(dir / "np_big.npy"); }), "big-endian");
  EXPECT_CONTAINS(ErrorOf([&] { ReadNpy(dir / "np_object.npy"); }), "object arrays");
  EXPECT_CONTAINS(ErrorOf([&] { ReadNpy(dir / "np_unicode.npy"); }), "unsupported dtype '<U2'");
}

}  // namespace
}  // namespace geolift

namespace geolift {
namespace {

// What a server sends is what a file holds: EncodeNpy / EncodeNpz give WriteNpy's and WriteNpz's
// bytes, and ReadNpz reads the encoded archive back, stored and deflated.
TEST(Npy, EncodedInMemoryEqualsTheFiles) {
  TempDir dir;
  const std::vector<float> depth = {1.5f, std::nanf(""), 3.25f, 4.0f, 5.0f, 6.0f};
  const std::vector<uint8_t> labels = {0, 1, 2, 3, 4, 5};
  const NpyArrayView depth_view(depth, {2, 3});
  WriteNpy(dir / "depth.npy", depth_view);
  EXPECT_EQ(EncodeNpy(depth_view), ReadBytes(dir / "depth.npy"));
  for (const bool compress : {false, true}) {
    const std::vector<std::pair<std::string, NpyArrayView>> arrays = {
        {"depth", depth_view}, {"labels", NpyArrayView(labels, {2, 3})}};
    const std::string bytes = EncodeNpz(arrays, compress);
    WriteBytes(dir / "maps.npz", bytes);
    const auto back = ReadNpz(dir / "maps.npz");
    ASSERT_EQ(back.size(), 2u);
    EXPECT_EQ(back.at("labels").Values<uint8_t>()[5], 5);
    EXPECT_EQ(back.at("depth").Values<float>()[2], 3.25f);
    EXPECT_TRUE(std::isnan(back.at("depth").Values<float>()[1]));
    if (!compress) {
      WriteNpz(dir / "file.npz", arrays, false);
      EXPECT_EQ(bytes.size(), ReadBytes(dir / "file.npz").size());
    }
  }
  EXPECT_EQ(EncodeNpz({}, false).size(), 22u);
  EXPECT_NE(ErrorOf([&] {
              EncodeNpz({{"a", depth_view}, {"a", depth_view}}, false);
            }).find("two arrays are named \"a\""),
            std::string::npos);
}

}  // namespace
}  // namespace geolift
