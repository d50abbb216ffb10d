#include "server/auth.h"

#include <openssl/evp.h>
#include <openssl/rand.h>

#include <algorithm>
#include <array>
#include <stdexcept>

namespace exo::server {
namespace {

constexpr std::string_view kPrefix = "exo_";
constexpr size_t kSecretBytes = 32;
constexpr size_t kTokenLength = 4 + 43;  // Prefix + unpadded base64url of 32 bytes.

bool IsBase64Url(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' ||
         c == '_';
}

}  // namespace

std::string GenerateToken() {
  std::array<unsigned char, kSecretBytes> bytes{};
  if (RAND_bytes(bytes.data(), static_cast<int>(bytes.size())) != 1) {
    // No safe fallback exists: a predictable token is worse than none.
    throw std::runtime_error("the system's random source failed");
  }
  static constexpr char kAlphabet[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
  std::string out(kPrefix);
  uint32_t acc = 0;
  int bits = 0;
  for (unsigned char b : bytes) {
    acc = (acc << 8) | b;
    bits += 8;
    while (bits >= 6) {
      bits -= 6;
      out += kAlphabet[(acc >> bits) & 63];
    }
  }
  if (bits > 0) out += kAlphabet[(acc << (6 - bits)) & 63];
  return out;
}

std::string HashToken(std::string_view token) {
  std::array<unsigned char, EVP_MAX_MD_SIZE> digest{};
  unsigned int length = 0;
  EVP_Digest(token.data(), token.size(), digest.data(), &length, EVP_sha256(), nullptr);
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex;
  hex.reserve(2 * length);
  for (unsigned int i = 0; i < length; ++i) {
    hex += kHex[digest[i] >> 4];
    hex += kHex[digest[i] & 15];
  }
  return hex;
}

StatusOr<std::string> BearerToken(std::string_view authorization) {
  if (authorization.empty()) {
    return UnauthenticatedError("missing 'Authorization: Bearer <token>' header");
  }
  constexpr std::string_view kScheme = "Bearer ";
  if (authorization.size() < kScheme.size() ||
      !std::equal(kScheme.begin(), kScheme.end(), authorization.begin(),
                  [](char a, char b) { return std::tolower(a) == std::tolower(b); })) {
    return UnauthenticatedError("the Authorization header must use the Bearer scheme");
  }
  std::string_view token = authorization.substr(kScheme.size());
  if (token.size() != kTokenLength || token.substr(0, kPrefix.size()) != kPrefix ||
      !std::all_of(token.begin() + kPrefix.size(), token.end(), IsBase64Url)) {
    return UnauthenticatedError("malformed bearer token (expected exo_ and 43 characters)");
  }
  return std::string(token);
}

StatusOr<storage::TokenRecord> Authenticate(storage::MapStore* store, std::string_view token) {
  StatusOr<storage::TokenRecord> record = store->FindToken(HashToken(token));
  if (!record.ok()) {
    if (record.status().code() == StatusCode::kNotFound) {
      return UnauthenticatedError("unknown bearer token");
    }
    return record.status();
  }
  if (record->revoked_at_s) return UnauthenticatedError("bearer token revoked");
  return record;
}

Status CheckAction(const storage::TokenRecord& token, Action action) {
  using storage::TokenKind;
  bool allowed = token.kind == TokenKind::kAdmin;
  const char* what = "";
  switch (action) {
    case Action::kListMaps:
      allowed = true;
      what = "list maps";
      break;
    case Action::kReadMap:
      allowed |= token.kind == TokenKind::kClinician;
      what = "read maps";
      break;
    case Action::kUpload:
      allowed |= token.kind == TokenKind::kDevice;
      what = "upload sessions";
      break;
    case Action::kRelocalise:
      allowed |= token.kind == TokenKind::kDevice;
      what = "relocalise";
      break;
    case Action::kAnnotate:
      allowed |= token.kind == TokenKind::kClinician;
      what = "correct maps and patient profiles";
      break;
    case Action::kMerge:
      what = "run merge jobs";
      break;
    case Action::kOperate:
      what = "read server metrics";
      break;
  }
  if (allowed) return Status::Ok();
  return PermissionDeniedError(std::string("a ") + storage::TokenKindName(token.kind) +
                               " token may not " + what);
}

bool MaySeeMap(const storage::TokenRecord& token, const std::string& map_name) {
  if (token.kind == storage::TokenKind::kAdmin) return true;
  return std::binary_search(token.map_names.begin(), token.map_names.end(), map_name);
}

std::string AuditActor(const storage::TokenRecord& token) {
  return std::string(storage::TokenKindName(token.kind)) + ":" + std::to_string(token.id) + ":" +
         token.name;
}

}  // namespace exo::server
