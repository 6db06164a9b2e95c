#include "core/binary_io.h"

#include <istream>
#include <ostream>
#include <string_view>

#include "core/error.h"

namespace embody {
namespace {

void checkTag(const char* magic, uint32_t version, const FormatTag& tag, const std::string& what) {
  if (std::memcmp(magic, tag.magic, 8) != 0) {
    const bool vowel = std::string_view("aeiouAEIOU").find(tag.name[0]) != std::string_view::npos;
    throw Error(what + (vowel ? ": not an " : ": not a ") + tag.name + " (magic is not " +
                std::string(tag.magic, 8) + ")");
  }
  const uint32_t oldest = tag.oldest == 0 ? tag.version : tag.oldest;
  if (version < oldest || version > tag.version) {
    throw Error(what + ": " + tag.name + " version " + std::to_string(version) +
                (oldest == tag.version ? ", this build reads version " + std::to_string(tag.version)
                                       : ", this build reads versions " + std::to_string(oldest) +
                                             " to " + std::to_string(tag.version)));
  }
}

}  // namespace

uint64_t fnv1a(const char* data, size_t n) {
  uint64_t h = 1469598103934665603ull;
  for (size_t i = 0; i < n; ++i) {
    h ^= static_cast<unsigned char>(data[i]);
    h *= 1099511628211ull;
  }
  return h;
}

void ByteWriter::putTag(const FormatTag& tag) {
  putArray(tag.magic, 8);
  put<uint32_t>(tag.version);
}

void ByteReader::need(size_t n, const char* field) const {
  if (pos_ + n > data_.size()) {
    throw Error(what_ + ": truncated (" + field + " needs " + std::to_string(n) +
                " bytes at offset " + std::to_string(pos_) + ", the file has " +
                std::to_string(data_.size()) + ")");
  }
}

std::string ByteReader::getBytes(size_t n, const char* field) {
  need(n, field);
  std::string s = data_.substr(pos_, n);
  pos_ += n;
  return s;
}

uint32_t ByteReader::getTag(const FormatTag& tag) {
  const std::string magic = getBytes(8, "magic");
  const uint32_t version = get<uint32_t>("version");
  checkTag(magic.data(), version, tag, what_);
  return version;
}

void writeTag(std::ostream& out, const FormatTag& tag) {
  out.write(tag.magic, 8);
  writeU32(out, tag.version);
}

uint32_t readTag(std::istream& in, const FormatTag& tag, const std::string& what) {
  char magic[8];
  if (!in.read(magic, 8)) {
    throw Error(what + ": truncated " + tag.name + " (reading the magic)");
  }
  // A wrong magic is reported as such even when the version is also unreadable.
  if (std::memcmp(magic, tag.magic, 8) != 0) checkTag(magic, tag.version, tag, what);
  const uint32_t version = readU32(in, what, tag.name, "the version");
  checkTag(magic, version, tag, what);
  return version;
}

void writeU32(std::ostream& out, uint32_t v) { out.write(reinterpret_cast<const char*>(&v), 4); }

uint32_t readU32(std::istream& in, const std::string& what, const char* name, const char* field) {
  uint32_t v = 0;
  if (!in.read(reinterpret_cast<char*>(&v), 4)) {
    throw Error(what + ": truncated " + std::string(name) + " (reading " + field + ")");
  }
  return v;
}

}  // namespace embody
