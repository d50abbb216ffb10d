#include "clients/cli/store_access.h"

#include <filesystem>
#include <utility>

namespace exo::cli {

StatusOr<StoreMap> OpenMapForReading(const std::string& db, const std::string& map_name) {
  if (!std::filesystem::is_regular_file(db)) {
    return NotFoundError("map store '" + db + "' does not exist");
  }
  storage::SqliteMapStoreOptions options;
  options.read_only = true;
  StatusOr<std::unique_ptr<storage::MapStore>> store = storage::OpenSqliteMapStore(db, options);
  if (!store.ok()) return store.status();
  StatusOr<storage::MapSummary> map = (*store)->FindMap(map_name);
  if (!map.ok()) {
    return NotFoundError("map '" + map_name + "' not found in '" + db +
                         "': " + map.status().message());
  }
  return StoreMap{std::move(*store), std::move(*map)};
}

}  // namespace exo::cli
