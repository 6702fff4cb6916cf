// NumPy array files: .npy (format 1.0, 2.0 when the header needs it; 1.0-3.0 read) and .npz (a zip
// archive of NAME.npy members, as numpy.savez / savez_compressed write it). Little-endian, C order.
// The bytes written are the ones numpy 1.24 writes for the same array; np.load reads them back.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "core/float16.h"

namespace geolift {

// The element types geolift reads and writes, with numpy's names for them.
enum class NpyDtype {
  kFloat32,  // '<f4'
  kFloat64,  // '<f8'
  kUInt8,    // '|u1'
  kInt8,     // '|i1'
  kUInt16,   // '<u2'
  kInt16,    // '<i2'
  kUInt32,   // '<u4'
  kInt32,    // '<i4'
  kUInt64,   // '<u8'
  kInt64,    // '<i8'
  kBool,     // '|b1'
  kFloat16,  // '<f2' (geolift::Float16, core/float16.h)
};

std::string_view NpyDescr(NpyDtype dtype);      // "<f4"
std::string_view NpyDtypeName(NpyDtype dtype);  // "float32"
size_t NpyItemSize(NpyDtype dtype);             // 4
bool NpyIsFloat(NpyDtype dtype);

// The dtype of a C++ element type (float -> kFloat32, uint8_t -> kUInt8, ...).
template <typename T>
constexpr NpyDtype NpyDtypeOf() {
  using U = std::remove_cv_t<T>;
  if constexpr (std::is_same_v<U, float>)
    return NpyDtype::kFloat32;
  else if constexpr (std::is_same_v<U, double>)
    return NpyDtype::kFloat64;
  else if constexpr (std::is_same_v<U, uint8_t>)
    return NpyDtype::kUInt8;
  else if constexpr (std::is_same_v<U, int8_t>)
    return NpyDtype::kInt8;
  else if constexpr (std::is_same_v<U, uint16_t>)
    return NpyDtype::kUInt16;
  else if constexpr (std::is_same_v<U, int16_t>)
    return NpyDtype::kInt16;
  else if constexpr (std::is_same_v<U, uint32_t>)
    return NpyDtype::kUInt32;
  else if constexpr (std::is_same_v<U, int32_t>)
    return NpyDtype::kInt32;
  else if constexpr (std::is_same_v<U, uint64_t>)
    return NpyDtype::kUInt64;
  else if constexpr (std::is_same_v<U, int64_t>)
    return NpyDtype::kInt64;
  else if constexpr (std::is_same_v<U, bool>)
    return NpyDtype::kBool;
  else if constexpr (std::is_same_v<U, Float16>)
    return NpyDtype::kFloat16;
  else
    static_assert(sizeof(U) == 0, "no npy dtype for this element type");
}

// "(2, 3)", "(5,)", "()": numpy's spelling of a shape, for messages.
std::string NpyShapeText(const std::vector<size_t>& shape);
// The number of elements of a shape (1 for rank 0); throws Error when it overflows size_t.
size_t NpyElementCount(const std::vector<size_t>& shape);

// Array data someone else owns: C order, native (little-endian) elements. It does not copy; the
// data must outlive the view.
struct NpyArrayView {
  NpyDtype dtype = NpyDtype::kFloat32;
  std::vector<size_t> shape;   // any rank: {H, W}, {H, W, 3}, {} for a scalar
  const void* data = nullptr;  // NpyElementCount(shape) * NpyItemSize(dtype) bytes
  size_t size_bytes = 0;

  NpyArrayView() = default;
  NpyArrayView(NpyDtype dtype_in, std::vector<size_t> shape_in, const void* data_in,
               size_t size_bytes_in)
      : dtype(dtype_in), shape(std::move(shape_in)), data(data_in), size_bytes(size_bytes_in) {}
  template <typename T>
  NpyArrayView(std::span<const T> values, std::vector<size_t> shape_in)
      : NpyArrayView(NpyDtypeOf<T>(), std::move(shape_in), values.data(), values.size_bytes()) {}
  template <typename T>
  NpyArrayView(const std::vector<T>& values, std::vector<size_t> shape_in)
      : NpyArrayView(std::span<const T>(values), std::move(shape_in)) {}

  size_t Elements() const { return NpyElementCount(shape); }
  // Throws Error (naming `where`) unless size_bytes matches the shape and the dtype.
  void Check(const std::string& where) const;
};

// An array read from a file: it owns its bytes.
struct NpyArray {
  NpyDtype dtype = NpyDtype::kFloat32;
  std::vector<size_t> shape;
  std::vector<uint8_t> bytes;  // C order, little-endian, Elements() * NpyItemSize(dtype)
  std::string source;          // "depth.npy" or "maps.npz:depth", for messages

  size_t Elements() const { return NpyElementCount(shape); }
  NpyArrayView View() const { return {dtype, shape, bytes.data(), bytes.size()}; }

  // The elements as T, whatever the stored numeric dtype (integers beyond float's 24 bits round).
  std::vector<float> AsFloat() const;
  std::vector<double> AsDouble() const;
  // The elements as int64; a float element must be a whole number (and a uint64 one fit), else
  // Error naming the source, the index and the value.
  std::vector<int64_t> AsInt64() const;

  // The elements in place; Error unless the dtype is exactly T's.
  template <typename T>
  std::span<const T> Values() const {
    CheckDtype(NpyDtypeOf<T>());
    return {reinterpret_cast<const T*>(bytes.data()), bytes.size() / sizeof(T)};
  }

 private:
  void CheckDtype(NpyDtype wanted) const;
};

// The .npy header for an array (magic, version, length, dict, padding): byte for byte numpy's,
// padded so that the data that follows it starts at a multiple of 64 bytes.
std::string NpyHeader(const NpyArrayView& array);

// Writes PATH.npy. The file is written under a temporary name in the same folder, synced and
// renamed into place, so an interrupted write never leaves a partial file under `path`.
// With `sync` false the fsync before the rename is skipped: the rename is still atomic, so a
// process that dies leaves either the old file or the whole new one, but after a power loss or an
// OS crash the new file may be short or empty; a caller that writes many files this way makes
// them durable at once later (syncfs) and checks what it finds after a crash.
void WriteNpy(const std::filesystem::path& path, const NpyArrayView& array, bool sync = true);
template <typename T>
void WriteNpy(const std::filesystem::path& path, const std::vector<T>& values,
              std::vector<size_t> shape, bool sync = true) {
  WriteNpy(path, NpyArrayView(values, std::move(shape)), sync);
}

// Reads an .npy file (format 1.0, 2.0 or 3.0). Errors name the file and the reason: not an npy
// file, a malformed header, truncated data, big-endian or unsupported dtypes, Fortran order,
// object arrays.
NpyArray ReadNpy(const std::filesystem::path& path);
// The same for the bytes of an .npy file held in memory; `where` names them in errors.
NpyArray ParseNpy(std::span<const uint8_t> file_bytes, const std::string& where);

// Writes an .npz archive: member NAME.npy for each (NAME, array), deflated when `compress`
// (numpy.savez_compressed) or stored (numpy.savez); atomically, as WriteNpy. Names must be
// non-empty and distinct. `sync` as for WriteNpy.
void WriteNpz(const std::filesystem::path& path,
              const std::vector<std::pair<std::string, NpyArrayView>>& arrays, bool compress,
              bool sync = true);

// The bytes of an .npy file, and of an .npz archive, in memory (for a server's responses): the
// same bytes WriteNpy and WriteNpz write.
std::string EncodeNpy(const NpyArrayView& array);
std::string EncodeNpz(const std::vector<std::pair<std::string, NpyArrayView>>& arrays,
                      bool compress);

// Reads every member of an .npz archive, keyed by name without ".npy" (as np.load does).
std::map<std::string, NpyArray> ReadNpz(const std::filesystem::path& path);

}  // namespace geolift
