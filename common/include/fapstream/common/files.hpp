// Whole-file reading and atomic writing.
#pragma once
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace fapstream {

// Reads a whole file. Throws Error("<path>: <strerror>") when it cannot be read, or when it
// is larger than max_bytes.
std::string read_text_file(const std::string& path, std::size_t max_bytes = std::size_t{1} << 31);
// (8 GiB by default; on a 32-bit target such as the page's WebAssembly build, 2 GiB.)
std::vector<std::uint8_t> read_binary_file(
    const std::string& path,
    std::size_t max_bytes = std::size_t{1} << (sizeof(std::size_t) > 4 ? 33 : 31));

// Writes to "<path>.tmp.<pid>" then renames over `path`, so readers never see a partial file
// and a failure leaves any previous file intact. Throws Error naming the path.
void write_file_atomic(const std::string& path, std::span<const std::uint8_t> bytes);
void write_file_atomic(const std::string& path, std::string_view text);

// Creates `dir` and its parents if missing. Throws Error.
void make_dirs(const std::string& dir);

}  // namespace fapstream
