#pragma once

#include <filesystem>
#include <string_view>

namespace sclera {

/// Writes `text` to `file` beside it (`file.tmp`) and renames it into place, so a crash never
/// leaves a half-written file and readers see the old or the new one whole.
/// @throws std::runtime_error when the file cannot be written, naming it and why.
void WriteTextFileAtomically(const std::filesystem::path& file, std::string_view text);

}  // namespace sclera
