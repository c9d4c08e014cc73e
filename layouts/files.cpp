#include "layouts/files.hpp"

#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "layouts/errors.hpp"

namespace cavsim {

void write_file_atomically(const std::string& path, const std::string& text) {
  namespace fs = std::filesystem;
  const fs::path target(path);
  std::error_code ec;
  if (target.has_parent_path()) fs::create_directories(target.parent_path(), ec);
  const std::string tmp = path + ".tmp" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary);
    out << text;
    out.close();  // a write error may show only when the buffer is flushed
    if (!out) {
      fs::remove(tmp, ec);
      throw InputError(path + ": cannot write file");
    }
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw InputError(path + ": cannot write file");
  }
}

}  // namespace cavsim
