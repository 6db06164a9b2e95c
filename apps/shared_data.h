// Defaults for data that only developers' and CI's checkouts have (../shared/data).
#pragma once

#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>

namespace embody::apps {

// The shared data directory, found without baking a source path into the binary:
// $EMBODY_SHARED_DATA when set (even if it does not exist: that turns the defaults off);
// else ../shared/data from the current directory (a checkout's root); else
// ../shared/data beside the checkout the executable was built in (<repo>/build/apps/embody
// -> <repo>/../shared/data). Empty when none exists.
inline std::filesystem::path sharedDataDir() {
  namespace fs = std::filesystem;
  if (const char* env = std::getenv("EMBODY_SHARED_DATA"); env && *env) return env;
  const fs::path from_cwd = fs::path("..") / "shared" / "data";
  if (fs::exists(from_cwd)) return from_cwd;
  std::error_code error;
  const fs::path exe = fs::read_symlink("/proc/self/exe", error);
  if (error) return {};
  const fs::path from_exe = exe.parent_path() / ".." / ".." / ".." / "shared" / "data";
  return fs::exists(from_exe) ? from_exe : fs::path();
}

// <shared data>/<name>, canonical; empty when absent.
inline std::filesystem::path defaultSharedData(const std::string& name) {
  const std::filesystem::path dir = sharedDataDir();
  if (dir.empty() || !std::filesystem::exists(dir / name)) return {};
  return std::filesystem::weakly_canonical(dir / name);
}

inline std::filesystem::path existingOrEmpty(const std::string& path) {
  if (path.empty()) return {};
  if (!std::filesystem::exists(path)) return {};
  return path;
}

}  // namespace embody::apps
