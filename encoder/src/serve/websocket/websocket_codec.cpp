#include "websocket_codec.hpp"

#include <algorithm>
#include <cctype>
#include <cstring>

namespace fapstream::ws {
namespace {

std::uint32_t rotl(std::uint32_t x, int n) { return (x << n) | (x >> (32 - n)); }

void sha1_block(std::array<std::uint32_t, 5>& h, const std::uint8_t* p) {
  std::uint32_t w[80];
  for (int i = 0; i < 16; ++i) {
    w[i] = (std::uint32_t{p[4 * i]} << 24) | (std::uint32_t{p[4 * i + 1]} << 16) |
           (std::uint32_t{p[4 * i + 2]} << 8) | std::uint32_t{p[4 * i + 3]};
  }
  for (int i = 16; i < 80; ++i) w[i] = rotl(w[i - 3] ^ w[i - 8] ^ w[i - 14] ^ w[i - 16], 1);
  std::uint32_t a = h[0], b = h[1], c = h[2], d = h[3], e = h[4];
  for (int i = 0; i < 80; ++i) {
    std::uint32_t f, k;
    if (i < 20) {
      f = (b & c) | (~b & d), k = 0x5A827999;
    } else if (i < 40) {
      f = b ^ c ^ d, k = 0x6ED9EBA1;
    } else if (i < 60) {
      f = (b & c) | (b & d) | (c & d), k = 0x8F1BBCDC;
    } else {
      f = b ^ c ^ d, k = 0xCA62C1D6;
    }
    const std::uint32_t t = rotl(a, 5) + f + e + k + w[i];
    e = d, d = c, c = rotl(b, 30), b = a, a = t;
  }
  h[0] += a, h[1] += b, h[2] += c, h[3] += d, h[4] += e;
}

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// RFC 7230 token characters (method and header names).
bool is_tchar(char c) {
  return std::isalnum(static_cast<unsigned char>(c)) ||
         std::strchr("!#$%&'*+-.^_`|~", c) != nullptr;
}

// Whether a comma-separated header value contains `token` (case-insensitive).
bool has_token(std::string_view value, std::string_view token) {
  while (!value.empty()) {
    const std::size_t comma = value.find(',');
    if (lower(trim(value.substr(0, comma))) == token) return true;
    if (comma == std::string_view::npos) break;
    value.remove_prefix(comma + 1);
  }
  return false;
}

int base64_value(char c) {
  if (c >= 'A' && c <= 'Z') return c - 'A';
  if (c >= 'a' && c <= 'z') return c - 'a' + 26;
  if (c >= '0' && c <= '9') return c - '0' + 52;
  if (c == '+') return 62;
  if (c == '/') return 63;
  return -1;
}

// A Sec-WebSocket-Key must be the base64 of 16 bytes: 22 characters + "==".
bool valid_key(std::string_view key) {
  if (key.size() != 24 || key[22] != '=' || key[23] != '=') return false;
  for (int i = 0; i < 22; ++i) {
    if (base64_value(key[i]) < 0) return false;
  }
  return (base64_value(key[21]) & 0x0F) == 0;  // the last character carries 2 bits only
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

bool ends_with(std::string_view s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}

}  // namespace

std::array<std::uint8_t, 20> sha1(std::span<const std::uint8_t> data) {
  std::array<std::uint32_t, 5> h = {0x67452301, 0xEFCDAB89, 0x98BADCFE, 0x10325476, 0xC3D2E1F0};
  std::size_t i = 0;
  for (; i + 64 <= data.size(); i += 64) sha1_block(h, data.data() + i);
  // Padding: 0x80, zeros, the bit length big-endian in the last 8 bytes of the last block.
  std::uint8_t tail[128] = {};
  const std::size_t rest = data.size() - i;
  if (rest > 0) std::memcpy(tail, data.data() + i, rest);
  tail[rest] = 0x80;
  const std::size_t tail_size = rest + 1 + 8 <= 64 ? 64 : 128;
  const std::uint64_t bits = static_cast<std::uint64_t>(data.size()) * 8;
  for (int b = 0; b < 8; ++b) tail[tail_size - 1 - b] = static_cast<std::uint8_t>(bits >> (8 * b));
  sha1_block(h, tail);
  if (tail_size == 128) sha1_block(h, tail + 64);
  std::array<std::uint8_t, 20> out{};
  for (int k = 0; k < 5; ++k) {
    for (int b = 0; b < 4; ++b) out[4 * k + b] = static_cast<std::uint8_t>(h[k] >> (24 - 8 * b));
  }
  return out;
}

std::string base64(std::span<const std::uint8_t> data) {
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((data.size() + 2) / 3 * 4);
  for (std::size_t i = 0; i < data.size(); i += 3) {
    const std::size_t n = std::min<std::size_t>(3, data.size() - i);
    std::uint32_t v = std::uint32_t{data[i]} << 16;
    if (n > 1) v |= std::uint32_t{data[i + 1]} << 8;
    if (n > 2) v |= data[i + 2];
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += n > 1 ? kAlphabet[(v >> 6) & 63] : '=';
    out += n > 2 ? kAlphabet[v & 63] : '=';
  }
  return out;
}

std::string accept_key(std::string_view client_key) {
  std::string s(client_key);
  s += "258EAFA5-E914-47DA-95CA-C5AB0DC85B11";  // RFC 6455 section 1.3
  const auto digest = sha1({reinterpret_cast<const std::uint8_t*>(s.data()), s.size()});
  return base64(digest);
}

HttpParse parse_request_head(std::span<const std::uint8_t> bytes) {
  HttpParse r;
  const std::string_view all(reinterpret_cast<const char*>(bytes.data()),
                             std::min(bytes.size(), kMaxRequestHead));
  const std::size_t end = all.find("\r\n\r\n");
  if (end == std::string_view::npos) {
    if (all.size() >= kMaxRequestHead) r.status = HttpParse::Status::kError, r.http_status = 431;
    return r;
  }
  auto bad = [&r](int status) {
    r.status = HttpParse::Status::kError;
    r.http_status = status;
    r.request = {};
    return r;
  };
  const std::string_view head = all.substr(0, end + 2);  // every line ends in "\r\n"
  std::size_t line_end = head.find("\r\n");
  const std::string_view line = head.substr(0, line_end);
  // Request line: METHOD SP target SP HTTP/x.y, nothing else.
  const std::size_t sp1 = line.find(' ');
  const std::size_t sp2 = sp1 == std::string_view::npos ? sp1 : line.find(' ', sp1 + 1);
  if (sp1 == 0 || sp2 == std::string_view::npos ||
      line.find(' ', sp2 + 1) != std::string_view::npos)
    return bad(400);
  const std::string_view method = line.substr(0, sp1);
  const std::string_view target = line.substr(sp1 + 1, sp2 - sp1 - 1);
  const std::string_view version = line.substr(sp2 + 1);
  if (!std::all_of(method.begin(), method.end(), is_tchar)) return bad(400);
  if (target.empty() || target.front() != '/') return bad(400);
  for (const char c : target) {
    if (static_cast<unsigned char>(c) <= 0x20 || static_cast<unsigned char>(c) >= 0x7F)
      return bad(400);
  }
  if (version.substr(0, 5) != "HTTP/") return bad(400);
  if (version != "HTTP/1.1" && version != "HTTP/1.0") return bad(505);
  r.request.method = std::string(method);
  const std::size_t q = target.find('?');
  r.request.path = std::string(target.substr(0, q));
  if (q != std::string_view::npos) r.request.query = std::string(target.substr(q + 1));

  while (line_end + 2 < head.size()) {
    const std::size_t start = line_end + 2;
    line_end = head.find("\r\n", start);
    const std::string_view h = head.substr(start, line_end - start);
    const std::size_t colon = h.find(':');
    // No obsolete line folding (a line starting with a space), no bare CR or LF inside.
    if (colon == 0 || colon == std::string_view::npos) return bad(400);
    const std::string_view name = h.substr(0, colon);
    if (!std::all_of(name.begin(), name.end(), is_tchar)) return bad(400);
    const std::string_view value = trim(h.substr(colon + 1));
    if (value.find_first_of("\r\n") != std::string_view::npos) return bad(400);
    std::string* field = nullptr;
    const std::string n = lower(name);
    if (n == "host") field = &r.request.host;
    if (n == "upgrade") field = &r.request.upgrade;
    if (n == "connection") field = &r.request.connection;
    if (n == "sec-websocket-key") field = &r.request.ws_key;
    if (n == "sec-websocket-version") field = &r.request.ws_version;
    if (field != nullptr) {
      if (!field->empty()) *field += ", ";
      *field += value;
    }
  }
  r.status = HttpParse::Status::kOk;
  r.head_size = end + 4;
  return r;
}

std::string check_upgrade(const HttpRequest& req) {
  if (req.method != "GET") return "the WebSocket upgrade needs GET";
  if (!has_token(req.upgrade, "websocket")) return "no Upgrade: websocket";
  if (!has_token(req.connection, "upgrade")) return "no Connection: Upgrade";
  if (req.host.empty()) return "no Host";
  if (!valid_key(req.ws_key)) return "missing or malformed Sec-WebSocket-Key";
  if (req.ws_version != "13") return "Sec-WebSocket-Version must be 13";
  return "";
}

std::string upgrade_response(const HttpRequest& req) {
  return "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
         "Sec-WebSocket-Accept: " +
         accept_key(req.ws_key) + "\r\n\r\n";
}

std::string_view reason_phrase(int status) {
  switch (status) {
    case 101:
      return "Switching Protocols";
    case 200:
      return "OK";
    case 400:
      return "Bad Request";
    case 403:
      return "Forbidden";
    case 404:
      return "Not Found";
    case 405:
      return "Method Not Allowed";
    case 426:
      return "Upgrade Required";
    case 431:
      return "Request Header Fields Too Large";
    case 500:
      return "Internal Server Error";
    case 503:
      return "Service Unavailable";
    case 505:
      return "HTTP Version Not Supported";
    default:
      return "Error";
  }
}

std::string response_head(int status, std::string_view content_type, std::uint64_t content_length,
                          std::string_view extra) {
  std::string s =
      "HTTP/1.1 " + std::to_string(status) + " " + std::string(reason_phrase(status)) + "\r\n";
  if (!content_type.empty()) s += "Content-Type: " + std::string(content_type) + "\r\n";
  s += "Content-Length: " + std::to_string(content_length) + "\r\n";
  // The page's files change with every build; a stale cached wasm next to a new page would
  // decode with the wrong codec.
  s += "Cache-Control: no-cache\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n";
  s += extra;
  s += "\r\n";
  return s;
}

std::string error_response(int status, bool head_only, std::string_view extra) {
  const std::string body = std::to_string(status) + " " + std::string(reason_phrase(status)) + "\n";
  std::string s = response_head(status, "text/plain; charset=utf-8", body.size(), extra);
  if (!head_only) s += body;
  return s;
}

std::optional<std::string> resolve_path(std::string_view path) {
  if (path.empty() || path.front() != '/' || path.size() > 1024) return std::nullopt;
  std::string decoded;
  for (std::size_t i = 0; i < path.size(); ++i) {
    char c = path[i];
    if (c == '%') {
      if (i + 2 >= path.size()) return std::nullopt;
      const int hi = hex_value(path[i + 1]), lo = hex_value(path[i + 2]);
      if (hi < 0 || lo < 0) return std::nullopt;
      c = static_cast<char>(hi * 16 + lo);
      i += 2;
    }
    if (c == '\0' || c == '\\') return std::nullopt;
    decoded += c;
  }
  if (decoded.back() == '/') decoded += "index.html";
  std::string out;
  std::string_view rest = std::string_view(decoded).substr(1);
  while (true) {
    const std::size_t slash = rest.find('/');
    const std::string_view seg = rest.substr(0, slash);
    // Empty, ".", ".." and hidden segments: nothing the page needs looks like that.
    if (seg.empty() || seg.front() == '.') return std::nullopt;
    if (!out.empty()) out += '/';
    out += seg;
    if (slash == std::string_view::npos) break;
    rest.remove_prefix(slash + 1);
  }
  return out;
}

std::string_view content_type_for(std::string_view name) {
  const std::string n = lower(name);
  struct Type {
    std::string_view ext, type;
  };
  static constexpr Type kTypes[] = {
      {".html", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"},
      {".wasm", "application/wasm"},
      {".json", "application/json"},
      {".css", "text/css; charset=utf-8"},
      {".png", "image/png"},
      {".jpg", "image/jpeg"},
      {".svg", "image/svg+xml"},
      {".glb", "model/gltf-binary"},
      {".txt", "text/plain; charset=utf-8"},
      {".map", "application/json"},
  };
  for (const Type& t : kTypes) {
    if (ends_with(n, t.ext)) return t.type;
  }
  return "application/octet-stream";
}

// ---- Frames ----

namespace {

void append_head(Bytes& out, Opcode op, std::size_t size, bool fin, bool masked) {
  out.push_back(static_cast<std::uint8_t>((fin ? 0x80 : 0x00) | static_cast<std::uint8_t>(op)));
  const std::uint8_t m = masked ? 0x80 : 0x00;
  if (size < 126) {
    out.push_back(static_cast<std::uint8_t>(m | size));
  } else if (size <= 0xFFFF) {
    out.push_back(m | 126);
    out.push_back(static_cast<std::uint8_t>(size >> 8));
    out.push_back(static_cast<std::uint8_t>(size));
  } else {
    out.push_back(m | 127);
    for (int b = 7; b >= 0; --b)
      out.push_back(static_cast<std::uint8_t>(std::uint64_t{size} >> (8 * b)));
  }
}

bool is_control(Opcode op) { return (static_cast<std::uint8_t>(op) & 0x08) != 0; }

bool valid_close_code(std::uint16_t c) {
  // Codes a peer may send (RFC 6455 section 7.4): 1004-1006 and 1015 are reserved for
  // reporting, 1012-1014 are IANA-registered later and accepted by browsers.
  return (c >= 1000 && c <= 1003) || (c >= 1007 && c <= 1014) || (c >= 3000 && c <= 4999);
}

// Strict UTF-8 (no overlongs, no surrogates, <= U+10FFFF): a close reason must be valid text.
bool valid_utf8(std::span<const std::uint8_t> s) {
  std::size_t i = 0;
  while (i < s.size()) {
    const std::uint8_t c = s[i];
    std::size_t n;
    std::uint32_t cp;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xE0) == 0xC0) {
      n = 1, cp = c & 0x1F;
    } else if ((c & 0xF0) == 0xE0) {
      n = 2, cp = c & 0x0F;
    } else if ((c & 0xF8) == 0xF0) {
      n = 3, cp = c & 0x07;
    } else {
      return false;
    }
    if (i + n >= s.size()) return false;
    for (std::size_t k = 1; k <= n; ++k) {
      if ((s[i + k] & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (s[i + k] & 0x3F);
    }
    static constexpr std::uint32_t kMin[] = {0, 0x80, 0x800, 0x10000};
    if (cp < kMin[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    i += n + 1;
  }
  return true;
}

}  // namespace

void append_frame(Bytes& out, Opcode op, std::span<const std::uint8_t> payload, bool fin) {
  append_head(out, op, payload.size(), fin, false);
  out.insert(out.end(), payload.begin(), payload.end());
}

void append_client_frame(Bytes& out, Opcode op, std::span<const std::uint8_t> payload,
                         std::array<std::uint8_t, 4> mask_key, bool fin) {
  append_head(out, op, payload.size(), fin, true);
  out.insert(out.end(), mask_key.begin(), mask_key.end());
  for (std::size_t i = 0; i < payload.size(); ++i) out.push_back(payload[i] ^ mask_key[i % 4]);
}

Bytes close_payload(std::uint16_t code, std::string_view reason) {
  reason = reason.substr(0, kMaxControlPayload - 2);
  // Sized once (not initializer list + insert: GCC 12 warns a false -Warray-bounds there).
  Bytes p(2 + reason.size());
  p[0] = static_cast<std::uint8_t>(code >> 8);
  p[1] = static_cast<std::uint8_t>(code);
  std::copy(reason.begin(), reason.end(), p.begin() + 2);
  return p;
}

bool append_fapstream_messages(Bytes& out, std::span<const std::uint8_t> framed) {
  // Check the split first, so a bad buffer appends nothing.
  std::size_t pos = 0;
  while (pos < framed.size()) {
    if (framed.size() - pos < 9) return false;
    const std::uint64_t len = std::uint64_t{framed[pos + 1]} | std::uint64_t{framed[pos + 2]} << 8 |
                              std::uint64_t{framed[pos + 3]} << 16 |
                              std::uint64_t{framed[pos + 4]} << 24;
    if (framed.size() - pos - 9 < len) return false;
    pos += 9 + static_cast<std::size_t>(len);
  }
  pos = 0;
  while (pos < framed.size()) {
    const std::size_t len = std::size_t{framed[pos + 1]} | std::size_t{framed[pos + 2]} << 8 |
                            std::size_t{framed[pos + 3]} << 16 | std::size_t{framed[pos + 4]} << 24;
    append_frame(out, Opcode::kBinary, framed.subspan(pos, 9 + len));
    pos += 9 + len;
  }
  return true;
}

FrameReader::FrameReader(std::uint64_t max_message_bytes) : max_message_(max_message_bytes) {}

bool FrameReader::in_message() const { return head_have_ > 0 || in_frame_ || fragmented_; }

bool FrameReader::fail(std::uint16_t code, std::string why) {
  close_code_ = code;
  error_ = std::move(why);
  return false;
}

bool FrameReader::feed(std::span<const std::uint8_t> in, Bytes& data,
                       std::vector<ControlFrame>& controls) {
  if (failed()) return false;
  std::size_t i = 0;
  while (i < in.size() && !closed_) {
    if (!in_frame_) {
      // Collect the header: 2 bytes, then the extended length and the mask key they announce.
      if (head_have_ < 2) {
        head_[head_have_++] = in[i++];
        continue;
      }
      const std::uint8_t len7 = head_[1] & 0x7F;
      const std::size_t need = 2 + (len7 == 126 ? 2 : len7 == 127 ? 8 : 0) + 4;
      if (head_have_ == 2) {
        // Everything decidable from the first two bytes is checked before reading on.
        const std::uint8_t b0 = head_[0];
        const std::uint8_t opcode = b0 & 0x0F;
        if (b0 & 0x70) return fail(kCloseProtocolError, "reserved bits set (no extension agreed)");
        if (opcode != 0x0 && opcode != 0x1 && opcode != 0x2 && opcode != 0x8 && opcode != 0x9 &&
            opcode != 0xA)
          return fail(kCloseProtocolError, "unknown opcode " + std::to_string(opcode));
        if (!(head_[1] & 0x80)) return fail(kCloseProtocolError, "client frame not masked");
        op_ = static_cast<Opcode>(opcode);
        fin_ = (b0 & 0x80) != 0;
        if (is_control(op_) && (!fin_ || len7 > kMaxControlPayload))
          return fail(kCloseProtocolError, "fragmented or oversized control frame");
        if (op_ == Opcode::kText)
          return fail(kCloseUnsupportedData, "text messages are not accepted (binary only)");
        if (op_ == Opcode::kContinuation && !fragmented_)
          return fail(kCloseProtocolError, "continuation frame with no message open");
        if (op_ == Opcode::kBinary && fragmented_)
          return fail(kCloseProtocolError, "new message while a fragmented one is open");
      }
      if (head_have_ < need) {
        head_[head_have_++] = in[i++];
        if (head_have_ < need) continue;
      }
      std::uint64_t len = len7;
      std::size_t at = 2;
      if (len7 == 126) {
        len = std::uint64_t{head_[2]} << 8 | head_[3];
        if (len < 126) return fail(kCloseProtocolError, "non-minimal 16-bit length");
        at = 4;
      } else if (len7 == 127) {
        len = 0;
        for (int b = 0; b < 8; ++b) len = len << 8 | head_[2 + b];
        if (len >> 63) return fail(kCloseProtocolError, "64-bit length with the top bit set");
        if (len <= 0xFFFF) return fail(kCloseProtocolError, "non-minimal 64-bit length");
        at = 10;
      }
      std::copy_n(head_.begin() + at, 4, mask_.begin());
      if (!is_control(op_)) {
        // The limit is checked on the stated length, before a byte of the payload is read.
        if (len > max_message_ - message_bytes_)
          return fail(kCloseTooBig,
                      "message longer than " + std::to_string(max_message_) + " bytes");
        message_bytes_ += len;
        fragmented_ = !fin_;
      }
      head_have_ = 0;
      in_frame_ = true;
      left_ = len;
      mask_pos_ = 0;
      control_.clear();
    }
    // Payload bytes.
    const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(left_, in.size() - i));
    for (std::size_t k = 0; k < n; ++k) {
      const std::uint8_t b = in[i + k] ^ mask_[(mask_pos_ + k) % 4];
      if (is_control(op_)) {
        control_.push_back(b);
      } else {
        data.push_back(b);
      }
    }
    i += n;
    left_ -= n;
    mask_pos_ += n;
    if (left_ > 0) continue;
    in_frame_ = false;
    if (!is_control(op_)) {
      if (fin_) message_bytes_ = 0, fragmented_ = false;
      continue;
    }
    ControlFrame cf;
    cf.op = op_;
    cf.payload = control_;
    if (op_ == Opcode::kClose) {
      if (cf.payload.size() == 1) return fail(kCloseProtocolError, "close payload of 1 byte");
      if (cf.payload.size() >= 2) {
        cf.close_code = static_cast<std::uint16_t>(cf.payload[0] << 8 | cf.payload[1]);
        if (!valid_close_code(cf.close_code))
          return fail(kCloseProtocolError, "invalid close code " + std::to_string(cf.close_code));
        if (!valid_utf8(std::span(cf.payload).subspan(2)))
          return fail(kCloseInvalidPayload, "close reason is not UTF-8");
      }
      closed_ = true;
    }
    controls.push_back(std::move(cf));
  }
  return true;
}

}  // namespace fapstream::ws
