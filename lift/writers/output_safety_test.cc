// Every writer refuses an OUT (or side file: .mtl, .bin) that is not a regular file, and leaves it
// as it was: a FIFO, a symbolic link (and its target), a directory, a character device. The output
// names by format.
#include <fcntl.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <fstream>
#include <functional>
#include <set>

#include "core/error.h"
#include "lift/writers/test_models.h"
#include "lift/writers/writers.h"

namespace geolift::lift {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

struct Target {
  const char* out;   // the file the writer is given
  const char* path;  // the file made special: OUT or a side file
  std::function<void(const LiftedModel&, const fs::path&)> write;
};

const std::vector<Target>& Targets() {
  static const std::vector<Target> kTargets = {
      {"m.city.json", "m.city.json", [](const auto& m, const auto& p) { WriteCityJson(m, p); }},
      {"m.obj", "m.obj", WriteObj},
      {"m.obj", "m.mtl", WriteObj},
      {"m.ply", "m.ply", WritePly},
      {"m.glb", "m.glb", WriteGltf},
      {"m.gltf", "m.gltf", WriteGltf},
      {"m.gltf", "m.bin", WriteGltf},
  };
  return kTargets;
}

// Runs the writer and expects an Error that names `special` and says what it is.
void ExpectRefused(const Target& t, const fs::path& dir, const std::string& kind) {
  try {
    t.write(test::TestModel(), dir / t.out);
    ADD_FAILURE() << t.path << " (" << kind << "): written";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr((dir / t.path).string())) << t.path;
    EXPECT_THAT(e.what(), HasSubstr(kind)) << t.path;
    EXPECT_THAT(e.what(), HasSubstr("not a regular file")) << t.path;
  }
}

// Nothing but `keep` is left in `dir` (no temporary file, no half output).
void ExpectOnly(const fs::path& dir, const std::set<std::string>& keep) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  EXPECT_EQ(names, keep);
}

TEST(OutputSafety, AFifoIsRefusedAndStaysAFifo) {
  for (const Target& t : Targets()) {
    const fs::path dir = test::FreshDir("safety_fifo");
    ASSERT_EQ(::mkfifo((dir / t.path).c_str(), 0600), 0);
    ExpectRefused(t, dir, "FIFO");
    EXPECT_TRUE(fs::is_fifo(fs::symlink_status(dir / t.path))) << t.path;
    ExpectOnly(dir, {t.path});
  }
}

TEST(OutputSafety, ASymbolicLinkIsRefusedAndItsTargetKept) {
  for (const Target& t : Targets()) {
    const fs::path dir = test::FreshDir("safety_link");
    std::ofstream(dir / "target") << "someone else's file";
    fs::create_symlink(dir / "target", dir / t.path);
    ExpectRefused(t, dir, "symbolic link");
    EXPECT_TRUE(fs::is_symlink(dir / t.path)) << t.path;
    EXPECT_EQ(test::ReadBytes(dir / "target"), "someone else's file") << t.path;
    ExpectOnly(dir, {t.path, "target"});
    // A dangling link is not followed either.
    fs::remove(dir / "target");
    ExpectRefused(t, dir, "symbolic link");
    EXPECT_FALSE(fs::exists(dir / "target")) << t.path;
  }
}

TEST(OutputSafety, ADirectoryIsRefused) {
  for (const Target& t : Targets()) {
    const fs::path dir = test::FreshDir("safety_dir");
    fs::create_directory(dir / t.path);
    ExpectRefused(t, dir, "directory");
    EXPECT_TRUE(fs::is_directory(dir / t.path));
  }
}

TEST(OutputSafety, ACharacterDeviceIsNeverReplaced) {
  // /dev/null itself is only checked: a writer with the defect would replace it.
  try {
    CheckOutputFile("/dev/null");
    ADD_FAILURE() << "/dev/null accepted";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("/dev/null: is a character device, not a regular file"));
  }
  // A device node of our own (as root): refused and kept.
  if (::geteuid() != 0) GTEST_SKIP() << "mknod of a character device needs root";
  for (const Target& t : Targets()) {
    const fs::path dir = test::FreshDir("safety_chardev");
    ASSERT_EQ(::mknod((dir / t.path).c_str(), S_IFCHR | 0666, ::makedev(1, 3)), 0);
    ExpectRefused(t, dir, "character device");
    EXPECT_TRUE(fs::is_character_file(dir / t.path)) << t.path;
    ExpectOnly(dir, {t.path});
  }
}

TEST(OutputSafety, ARegularFileOrANewNameIsWritten) {
  const fs::path dir = test::FreshDir("safety_regular");
  EXPECT_NO_THROW(CheckOutputFile(dir / "new.obj"));
  EXPECT_NO_THROW(CheckOutputFile(dir / "no such dir" / "new.obj"));
  std::ofstream(dir / "old.ply") << "old";
  WritePly(test::TestModel(), dir / "old.ply");
  EXPECT_TRUE(fs::is_regular_file(fs::symlink_status(dir / "old.ply")));
  EXPECT_NE(test::ReadBytes(dir / "old.ply"), "old");
}

TEST(ModelFormatFor, TheExtensionMustFitTheFormat) {
  EXPECT_EQ(ModelFormatFor("cityjson", "a/m.city.json"), ModelFormat::kCityJson);
  EXPECT_EQ(ModelFormatFor("cityjson", "m.cityjson"), ModelFormat::kCityJson);
  EXPECT_EQ(ModelFormatFor("obj", "m.OBJ"), ModelFormat::kObj);
  EXPECT_EQ(ModelFormatFor("ply", "m.ply"), ModelFormat::kPly);
  EXPECT_EQ(ModelFormatFor("gltf", "m.gltf"), ModelFormat::kGltfJson);
  EXPECT_EQ(ModelFormatFor("gltf", "m.glb"), ModelFormat::kGlb);
  for (const auto& [format, out] :
       std::vector<std::pair<std::string, std::string>>{{"gltf", "m.obj"},
                                                        {"gltf", "m"},
                                                        {"obj", "m.ply"},
                                                        {"ply", "m.glb"},
                                                        {"cityjson", "m.gltf"},
                                                        {"cityjson", "m.jsonl"}}) {
    try {
      ModelFormatFor(format, out);
      ADD_FAILURE() << format << " " << out << ": accepted";
    } catch (const UsageError& e) {
      EXPECT_THAT(e.what(), HasSubstr(out));
    }
  }
  EXPECT_EQ(FilesWritten(ModelFormat::kObj, "d/m.obj"),
            (std::vector<fs::path>{"d/m.obj", "d/m.mtl"}));
  EXPECT_EQ(FilesWritten(ModelFormat::kGltfJson, "d/m.gltf"),
            (std::vector<fs::path>{"d/m.gltf", "d/m.bin"}));
  EXPECT_EQ(FilesWritten(ModelFormat::kGlb, "d/m.glb"), (std::vector<fs::path>{"d/m.glb"}));
}

}  // namespace
}  // namespace geolift::lift
