#pragma once
// Writing files so that no reader ever sees one half-written; used by every library above.
#include <string>
#include <utility>
#include <vector>

namespace cavsim {

// The whole content of the file at path (bytes as they are). Throws InputError naming the
// path when it is not a regular file or cannot be read.
std::string read_file_text(const std::string& path);

// Writes text to path via a temporary file in the same directory and a rename, so a
// reader never sees a half-written file. Creates missing parent directories. Throws
// InputError naming the path when it cannot be written.
void write_file_atomically(const std::string& path, const std::string& text);

// Writes a report's files (name relative to dir → text) all or none: each into a staging
// folder inside dir first, then, once every one is written, renamed into place, the files
// they replace kept aside until all are in. Creates dir. Throws InputError naming the file
// and the reason when one cannot be written or placed; dir is then as it was.
void write_files_atomically(const std::string& dir, const std::vector<std::pair<std::string, std::string>>& files);

}  // namespace cavsim
