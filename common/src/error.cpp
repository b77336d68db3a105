#include "fapstream/common/error.hpp"

namespace fapstream {

void fail_at(std::string_view source, std::size_t line, std::string_view reason) {
  std::string msg(source);
  if (line > 0) msg += ":" + std::to_string(line);
  msg += ": ";
  msg += reason;
  throw Error(msg);
}

void fail_at_offset(std::string_view source, std::size_t offset, std::string_view reason) {
  std::string msg(source);
  msg += ": offset " + std::to_string(offset) + ": ";
  msg += reason;
  throw Error(msg);
}

}  // namespace fapstream
