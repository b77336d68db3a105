// Force-included into every file of the WebAssembly build (web/wasm/build-wasm): Debian 12's
// emscripten (3.1.6) ships a libc++ without std::bit_cast, which protocol/ uses to read f32 /
// f64 fields. Clang's builtin does exactly what the standard one does.
#pragma once
#include <bit>
#include <type_traits>

#if !defined(__cpp_lib_bit_cast)
namespace std {
template <class To, class From>
requires(sizeof(To) == sizeof(From) && is_trivially_copyable_v<To> &&
         is_trivially_copyable_v<From>) constexpr To bit_cast(const From& from) noexcept {
  return __builtin_bit_cast(To, from);
}
}  // namespace std
#endif
