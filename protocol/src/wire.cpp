#include "fapstream/protocol/wire.hpp"

namespace fapstream {

std::string_view msg_type_name(MsgType type) {
  switch (type) {
    case MsgType::kHello:
      return "Hello";
    case MsgType::kSessionInfo:
      return "SessionInfo";
    case MsgType::kError:
      return "Error";
    case MsgType::kModel:
      return "Model";
    case MsgType::kFdps:
      return "Fdps";
    case MsgType::kFat:
      return "Fat";
    case MsgType::kFapFrame:
      return "FapFrame";
    case MsgType::kEndOfStream:
      return "EndOfStream";
  }
  return "unknown";
}

std::string_view error_code_name(ErrorCode code) {
  switch (code) {
    case ErrorCode::kVersionMismatch:
      return "version mismatch";
    case ErrorCode::kBadToken:
      return "bad token";
    case ErrorCode::kTooManyClients:
      return "too many clients";
    case ErrorCode::kBadMessage:
      return "bad message";
    case ErrorCode::kShuttingDown:
      return "server shutting down";
    case ErrorCode::kUnsupportedMode:
      return "unsupported mode";
    case ErrorCode::kInternal:
      return "internal error";
  }
  return "unknown error";
}

std::string_view codec_name(CodecId codec) {
  switch (codec) {
    case CodecId::kMpeg4:
      return "mpeg4";
    case CodecId::kFapstream:
      return "fapstream";
  }
  return "unknown";
}

}  // namespace fapstream
