#pragma once
// The PostgreSQL store: the Store interface (store.hpp) on a PostgreSQL database shared by any
// number of hatpd processes, through libpq.
#include <memory>
#include <string>

#include "hatp/server/store.hpp"

namespace hatp::server {

struct PostgresStoreOptions {
  size_t connections = 4;  // the pool: calls from this many threads run at once
};

// True for a libpq connection URI (postgresql://... or postgres://...).
bool isPostgresUri(const std::string& text);

// Connects, creates or migrates the schema (in the connection's current schema, `public`
// unless the connection string sets search_path), and refuses a schema that holds other
// tables or a newer schema version. Throws StoreError naming the database (password
// redacted).
std::unique_ptr<Store> openPostgresStore(const std::string& conninfo,
                                         const PostgresStoreOptions& options = {});

// The connection string with any password replaced by "***", for logs.
std::string redactedConninfo(const std::string& conninfo);

// The schema version this build creates and reads.
int postgresSchemaVersion();

}  // namespace hatp::server
