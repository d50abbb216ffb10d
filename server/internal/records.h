// Stored records in their wire form, shared by the route files. Internal to server/.
#ifndef EXO_SERVER_INTERNAL_RECORDS_H_
#define EXO_SERVER_INTERNAL_RECORDS_H_

#include "api/exosense.pb.h"
#include "storage/map_store.h"

namespace exo::server::internal {

api::v1::GridInfo ToProto(const storage::GridInfo& g);
api::v1::MapSummary ToProto(const storage::MapSummary& m);
api::v1::Version ToProto(const storage::VersionRecord& v);
// With the URL of its colour image.
api::v1::Keyframe ToProto(int64_t map_id, const storage::KeyframeRecord& k);

}  // namespace exo::server::internal

#endif  // EXO_SERVER_INTERNAL_RECORDS_H_
