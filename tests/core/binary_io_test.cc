#include "core/binary_io.h"

#include <gtest/gtest.h>

#include <sstream>
#include <string>

#include "core/error.h"
#include "core/random.h"

namespace embody {
namespace {

constexpr FormatTag kTopologyLike{"EMBDTOPO", 1, "tracking topology"};
constexpr FormatTag kDatabaseLike{"EMBODYDB", 1, "embody database"};

std::string errorOf(const std::string& bytes, const FormatTag& tag) {
  std::istringstream in(bytes);
  try {
    readTag(in, tag, "x.bin");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(BinaryIo, TagRoundTripsAsMagicThenLittleEndianVersion) {
  std::ostringstream out;
  writeTag(out, kTopologyLike);
  writeU32(out, 0x04030201u);
  EXPECT_EQ(out.str(), std::string("EMBDTOPO\x01\0\0\0\x01\x02\x03\x04", 16));
  std::istringstream in(out.str());
  readTag(in, kTopologyLike, "x.bin");
  EXPECT_EQ(readU32(in, "x.bin", kTopologyLike.name, "the count"), 0x04030201u);
}

TEST(BinaryIo, ErrorsNameTheFileAndTheFormat) {
  std::ostringstream out;
  writeTag(out, kDatabaseLike);
  const std::string good = out.str();
  EXPECT_EQ(errorOf("NOTADB" + good.substr(6), kDatabaseLike),
            "x.bin: not an embody database (magic is not EMBODYDB)");
  EXPECT_EQ(errorOf("XMBDTOPO" + good.substr(8), kTopologyLike),
            "x.bin: not a tracking topology (magic is not EMBDTOPO)");
  std::string version = good;
  version[8] = 2;
  EXPECT_EQ(errorOf(version, kDatabaseLike),
            "x.bin: embody database version 2, this build reads version 1");
  EXPECT_EQ(errorOf(good.substr(0, 5), kDatabaseLike),
            "x.bin: truncated embody database (reading the magic)");
  EXPECT_EQ(errorOf(good.substr(0, 10), kDatabaseLike),
            "x.bin: truncated embody database (reading the version)");
}

// A tag with `oldest` reads every version from oldest to version and says which it read.
TEST(BinaryIo, ReadersAcceptAVersionRange) {
  constexpr FormatTag kRange{"EMBODYMD", 3, "embody model", 2};
  for (uint32_t v : {1u, 2u, 3u, 4u}) {
    std::ostringstream out;
    writeTag(out, FormatTag{"EMBODYMD", v, "embody model"});
    std::istringstream in(out.str());
    if (v == 2 || v == 3) {
      EXPECT_EQ(readTag(in, kRange, "x.bin"), v);
      const std::string bytes = out.str();  // the reader keeps a reference to its data
      ByteReader r(bytes, "x.bin");
      EXPECT_EQ(r.getTag(kRange), v);
    } else {
      EXPECT_EQ(errorOf(out.str(), kRange), "x.bin: embody model version " + std::to_string(v) +
                                                ", this build reads versions 2 to 3");
    }
  }
}

TEST(Uniform53, IsTheTopBitsOfTheEngine) {
  struct Fixed {
    uint64_t value;
    uint64_t operator()() { return value; }
  };
  Fixed zero{0}, ones{~uint64_t{0}};
  EXPECT_EQ(uniform53(zero), 0.0);
  EXPECT_EQ(uniform53Midpoint(zero), 0x1p-54);
  EXPECT_LT(uniform53(ones), 1.0);
  EXPECT_EQ(uniform53Midpoint(ones), 1.0);  // 1 - 2^-54 rounds to 1: never 0, at most 1
}

}  // namespace
}  // namespace embody
