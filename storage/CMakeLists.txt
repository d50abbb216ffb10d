exo_library(exo_storage
  SOURCES
    internal/blob_hash.cc
    internal/payload_codec.cc
    internal/schema.cc
    internal/sqlite_db.cc
    internal/store_ops.cc
    internal/store_profiles.cc
    internal/store_read.cc
    internal/store_jobs.cc
    internal/store_tokens.cc
    internal/store_versions.cc
    internal/store_write.cc
    internal/writer_lock.cc
    sqlite_map_store.cc
  PUBLIC_DEPS exo_core
  PRIVATE_DEPS SQLite::SQLite3 OpenSSL::Crypto ZLIB::ZLIB nlohmann_json::nlohmann_json)

exo_test(storage_test
  SOURCES
    internal/fault_vfs.cc
    internal/fault_vfs_test.cc
    internal/payload_codec_test.cc
    internal/schema_test.cc
    map_store_model_test.cc
    sqlite_map_store_test.cc
  DEPS exo_storage SQLite::SQLite3)
