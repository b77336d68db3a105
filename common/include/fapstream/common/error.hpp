// Errors raised by fapstream readers and checks.
#pragma once
#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>

namespace fapstream {

// Every reader of untrusted input (files, flags) throws Error with a message that names
// what and where: "<source>:<line>: <reason>" for text, "<source>: offset N: <reason>" for binary.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

// Throws Error("<source>:<line>: <reason>"). line is 1-based; 0 omits it.
[[noreturn]] void fail_at(std::string_view source, std::size_t line, std::string_view reason);

// Throws Error("<source>: offset <offset>: <reason>") for binary formats.
[[noreturn]] void fail_at_offset(std::string_view source, std::size_t offset,
                                 std::string_view reason);

}  // namespace fapstream
