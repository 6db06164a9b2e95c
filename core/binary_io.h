// Little-endian binary files: the tag every embody binary format opens with (an 8-byte
// magic and a uint32 version), a byte-string writer and a bounds-checked reader whose
// errors name the file and the field, and the FNV-1a content hash. The build hosts are
// little-endian (checked below), so scalars are copied as they are in memory.
#pragma once

#include <bit>
#include <cstdint>
#include <cstring>
#include <iosfwd>
#include <string>

namespace embody {

static_assert(std::endian::native == std::endian::little,
              "embody's binary formats are little-endian");
static_assert(sizeof(double) == 8 && sizeof(float) == 4);

// A format's identity: `magic` is exactly 8 characters ("EMBODYDB"), `name` what an error
// calls it ("embody database"). Readers accept versions oldest..version (oldest 0: only
// `version`); writers write `version`.
struct FormatTag {
  const char* magic;
  uint32_t version;
  const char* name;
  uint32_t oldest = 0;
};

// FNV-1a, 64 bits, of n bytes.
uint64_t fnv1a(const char* data, size_t n);

class ByteWriter {
 public:
  template <typename T>
  void put(const T& v) {
    buffer_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  template <typename T>
  void putArray(const T* v, size_t n) {
    buffer_.append(reinterpret_cast<const char*>(v), n * sizeof(T));
  }
  void putBytes(const std::string& s) { buffer_ += s; }
  void putTag(const FormatTag& tag);  // magic, then version
  std::string& buffer() { return buffer_; }

 private:
  std::string buffer_;
};

// Reads from a byte string it does not own; `what` (usually the file) starts every error.
class ByteReader {
 public:
  ByteReader(const std::string& data, std::string what) : data_(data), what_(std::move(what)) {}
  // Throws embody::Error "<what>: truncated (<field> needs n bytes at offset ...)".
  void need(size_t n, const char* field) const;
  template <typename T>
  T get(const char* field) {
    need(sizeof(T), field);
    T v;
    std::memcpy(&v, data_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return v;
  }
  template <typename T>
  void getArray(T* v, size_t n, const char* field) {
    need(n * sizeof(T), field);
    std::memcpy(v, data_.data() + pos_, n * sizeof(T));
    pos_ += n * sizeof(T);
  }
  std::string getBytes(size_t n, const char* field);
  // Reads the magic and version and checks them against `tag`; returns the version. Throws
  // embody::Error "<what>: not a(n) <name> (magic is not <magic>)" or "<what>: <name>
  // version N, this build reads version M" (or "versions L to M").
  uint32_t getTag(const FormatTag& tag);
  size_t pos() const { return pos_; }
  const std::string& what() const { return what_; }

 private:
  const std::string& data_;
  std::string what_;
  size_t pos_ = 0;
};

// The same for streams, for formats that are written and read piecewise.
void writeTag(std::ostream& out, const FormatTag& tag);
// Returns the version; throws as ByteReader::getTag, and "<what>: truncated <name>
// (reading the magic)" on a short stream.
uint32_t readTag(std::istream& in, const FormatTag& tag, const std::string& what);
void writeU32(std::ostream& out, uint32_t v);
// Throws embody::Error "<what>: truncated <name> (reading <field>)".
uint32_t readU32(std::istream& in, const std::string& what, const char* name, const char* field);

}  // namespace embody
