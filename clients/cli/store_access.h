// Opening a map store for the CLI's read-only commands (eval terrain/traversability, terrain,
// relocalize, localize): one place for the existence check, the read-only open and the map look-up,
// so that every command names a missing file or map the same way.
#ifndef EXO_CLIENTS_CLI_STORE_ACCESS_H_
#define EXO_CLIENTS_CLI_STORE_ACCESS_H_

#include <memory>
#include <string>

#include "core/status.h"
#include "storage/map_store.h"

namespace exo::cli {

struct StoreMap {
  std::unique_ptr<storage::MapStore> store;
  storage::MapSummary map;
};

// Opens `db` read-only and finds `map_name` in it. NotFound naming the file when it does not
// exist or the map when it is not there; the store's own error when it cannot be opened.
StatusOr<StoreMap> OpenMapForReading(const std::string& db, const std::string& map_name);

}  // namespace exo::cli

#endif  // EXO_CLIENTS_CLI_STORE_ACCESS_H_
