#pragma once
// Writing files so that no reader ever sees one half-written; used by every library above.
#include <string>

namespace cavsim {

// Writes text to path via a temporary file in the same directory and a rename, so a
// reader never sees a half-written file. Creates missing parent directories. Throws
// InputError naming the path when it cannot be written.
void write_file_atomically(const std::string& path, const std::string& text);

}  // namespace cavsim
