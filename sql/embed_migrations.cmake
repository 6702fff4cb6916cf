# Writes OUTPUT: a C++ source holding every sql/migrations/NNNN_name.sql as a raw string literal.
file(GLOB files "${MIGRATIONS_DIR}/*.sql")
list(SORT files)
set(body "")
set(last_version 0)
foreach(f IN LISTS files)
  get_filename_component(stem "${f}" NAME_WE)
  if(NOT stem MATCHES "^([0-9][0-9][0-9][0-9])_([a-z0-9_]+)$")
    message(FATAL_ERROR "migration file name must be NNNN_name.sql: ${f}")
  endif()
  math(EXPR version "${CMAKE_MATCH_1}")
  set(name "${CMAKE_MATCH_2}")
  math(EXPR expected "${last_version} + 1")
  if(NOT version EQUAL expected)
    message(FATAL_ERROR "migrations must be numbered 0001, 0002, ... without gaps: ${f}")
  endif()
  set(last_version ${version})
  file(READ "${f}" sql)
  string(APPEND body "    {${version}, \"${name}\", R\"geolift_sql(${sql})geolift_sql\"},\n")
endforeach()
file(WRITE "${OUTPUT}.tmp"
"// Generated from sql/migrations by sql/embed_migrations.cmake. Do not edit.\n"
"#include \"sql/migrate.h\"\n"
"namespace geolift::sql {\nextern const std::vector<Migration> kEmbeddedMigrations;\n"
"const std::vector<Migration> kEmbeddedMigrations = {\n${body}};\n"
"}  // namespace geolift::sql\n")
file(COPY_FILE "${OUTPUT}.tmp" "${OUTPUT}" ONLY_IF_DIFFERENT)
