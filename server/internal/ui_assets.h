// The web viewer's files (clients/web/), compiled into the server by cmake/embed_files.cmake.
// Internal to server/.
#ifndef EXO_SERVER_INTERNAL_UI_ASSETS_H_
#define EXO_SERVER_INTERNAL_UI_ASSETS_H_

#include <string_view>
#include <vector>

namespace exo::server::internal {

struct UiAsset {
  std::string_view name;          // File name, e.g. "app.js".
  std::string_view content_type;  // e.g. "text/javascript; charset=utf-8".
  std::string_view body;
};

const std::vector<UiAsset>& UiAssets();

}  // namespace exo::server::internal

#endif  // EXO_SERVER_INTERNAL_UI_ASSETS_H_
