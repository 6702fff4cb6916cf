#include "core/input_file.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <fstream>

#include "core/error.h"
#include "core/json_file.h"

namespace fs = std::filesystem;

namespace geolift {
namespace {

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

fs::path TempPath(const std::string& name) {
  return fs::temp_directory_path() / ("geolift_input_file_test_" + std::to_string(getpid()) + name);
}

TEST(InputFile, TextFilesLoseTheirByteOrderMark) {
  const fs::path path = TempPath("bom.csv");
  std::ofstream(path, std::ios::binary) << "\xEF\xBB\xBFsfm_x,sfm_y\n1,2\n";
  EXPECT_EQ(ReadTextFile(path), "sfm_x,sfm_y\n1,2\n");
  fs::remove(path);
  EXPECT_EQ(StripUtf8Bom("abc"), "abc");
  EXPECT_EQ(StripUtf8Bom("\xEF\xBB"), "\xEF\xBB");
}

// A FIFO with no writer would block the open (and GDAL or yaml-cpp with it) forever.
TEST(InputFile, AFifoIsRefusedAtOnceNotWaitedOn) {
  const fs::path path = TempPath("fifo");
  ASSERT_EQ(mkfifo(path.c_str(), 0600), 0);
  const std::string why = ErrorOf([&] { ReadTextFile(path); });
  EXPECT_NE(why.find(path.string()), std::string::npos) << why;
  EXPECT_NE(why.find("FIFO"), std::string::npos) << why;
  EXPECT_NE(ErrorOf([&] { RequireRegularFileOrDirectory(path); }).find("FIFO"), std::string::npos);
  fs::remove(path);
}

TEST(InputFile, DevicesAndDirectoriesAreNotTextFiles) {
  EXPECT_NE(ErrorOf([] { ReadTextFile("/dev/zero"); }).find("character device"), std::string::npos);
  EXPECT_NE(ErrorOf([] { ReadTextFile("/tmp"); }).find("directory"), std::string::npos);
  EXPECT_EQ(ErrorOf([] { RequireRegularFileOrDirectory("/tmp"); }), "");
  EXPECT_NE(ErrorOf([] { ReadTextFile("/no/such/file"); }).find("/no/such/file"),
            std::string::npos);
}

// /proc/self/mem is a regular file whose first page cannot be read (EIO): an error naming it.
TEST(InputFile, AReadErrorNamesTheFile) {
  const std::string why = ErrorOf([] { ReadTextFile("/proc/self/mem"); });
  EXPECT_NE(why.find("/proc/self/mem: read error"), std::string::npos) << why;
}

TEST(InputFile, Utf8IsCheckedStrictly) {
  EXPECT_TRUE(IsValidUtf8("plain"));
  EXPECT_TRUE(
      IsValidUtf8("Stra\xC3\x9F"
                  "e \xF0\x9F\x8F\xA0"));
  EXPECT_FALSE(IsValidUtf8("caf\xE9"));           // Latin-1
  EXPECT_FALSE(IsValidUtf8("\xC0\xAF"));          // overlong '/'
  EXPECT_FALSE(IsValidUtf8("\xED\xA0\x80"));      // a surrogate
  EXPECT_FALSE(IsValidUtf8("\xF4\x90\x80\x80"));  // past U+10FFFF
  EXPECT_FALSE(IsValidUtf8("\xE2\x82"));          // cut short
  const std::string why = ErrorOf([] { CheckUtf8Text("caf\xE9", "the name", "f.json"); });
  EXPECT_EQ(why, "f.json: the name is not valid UTF-8 (byte 4 of it)");
  const std::string nul = ErrorOf([] { CheckUtf8Text(std::string("a\0b", 3), "x", "w"); });
  EXPECT_NE(nul.find("NUL"), std::string::npos);
}

TEST(JsonFile, ParsesJsonAndNamesWhereItIsNot) {
  EXPECT_EQ(ParseJsonText(R"({"a": [1, 2]})", "x.json")["a"][1], 2);
  try {
    ParseJsonText("{\"a\": ", "dets.json");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()).rfind("dets.json: not valid JSON: ", 0), 0u) << e.what();
  }
  const fs::path path = fs::path(::testing::TempDir()) / "geolift_json_file_test.json";
  { std::ofstream(path) << "\xEF\xBB\xBF{\"b\": true}"; }
  EXPECT_TRUE(ReadJsonFile(path)["b"].get<bool>());  // the byte order mark is dropped
  fs::remove(path);
  EXPECT_THROW(ReadJsonFile(path), Error);  // missing: named by ReadTextFile
}

}  // namespace
}  // namespace geolift
