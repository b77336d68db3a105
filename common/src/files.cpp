#include "fapstream/common/files.hpp"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "fapstream/common/error.hpp"

namespace fapstream {
namespace {

template <class Out>
Out read_all(const std::string& path, std::size_t max_bytes) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(path + ": cannot open: " + std::strerror(errno));
  f.seekg(0, std::ios::end);
  const auto size = static_cast<std::streamoff>(f.tellg());
  if (size < 0) throw Error(path + ": cannot determine size");
  if (static_cast<std::uintmax_t>(size) > max_bytes)
    throw Error(path + ": file is " + std::to_string(size) + " bytes, more than the limit of " +
                std::to_string(max_bytes));
  f.seekg(0);
  Out out(static_cast<std::size_t>(size), {});
  if (size > 0 && !f.read(reinterpret_cast<char*>(out.data()), size))
    throw Error(path + ": read failed");
  return out;
}

}  // namespace

std::string read_text_file(const std::string& path, std::size_t max_bytes) {
  return read_all<std::string>(path, max_bytes);
}

std::vector<std::uint8_t> read_binary_file(const std::string& path, std::size_t max_bytes) {
  return read_all<std::vector<std::uint8_t>>(path, max_bytes);
}

void write_file_atomic(const std::string& path, std::span<const std::uint8_t> bytes) {
  // Write a sibling temp file and rename it: a crash or full disk never leaves a half file
  // under the final name.
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  {
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) throw Error(path + ": cannot create " + tmp + ": " + std::strerror(errno));
    const bool ok =
        (bytes.empty() || std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size());
    const bool closed = std::fclose(f) == 0;
    if (!ok || !closed) {
      std::remove(tmp.c_str());
      throw Error(path + ": write failed: " + std::strerror(errno));
    }
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int e = errno;
    std::remove(tmp.c_str());
    throw Error(path + ": cannot rename " + tmp + ": " + std::strerror(e));
  }
}

void write_file_atomic(const std::string& path, std::string_view text) {
  write_file_atomic(path, std::span<const std::uint8_t>(
                              reinterpret_cast<const std::uint8_t*>(text.data()), text.size()));
}

void make_dirs(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw Error(dir + ": cannot create folder: " + ec.message());
}

}  // namespace fapstream
