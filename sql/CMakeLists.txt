file(GLOB GEOLIFT_MIGRATIONS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/migrations/*.sql)
set(GEOLIFT_MIGRATIONS_CC ${CMAKE_CURRENT_BINARY_DIR}/migrations_data.cc)
add_custom_command(
  OUTPUT ${GEOLIFT_MIGRATIONS_CC}
  COMMAND ${CMAKE_COMMAND} -DMIGRATIONS_DIR=${CMAKE_CURRENT_SOURCE_DIR}/migrations
          -DOUTPUT=${GEOLIFT_MIGRATIONS_CC} -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_migrations.cmake
  DEPENDS ${GEOLIFT_MIGRATIONS} ${CMAKE_CURRENT_SOURCE_DIR}/embed_migrations.cmake
  COMMENT "Embedding schema migrations")

geolift_add_library(sql
  SOURCES connection.h connection.cc prepared.h migrate.h migrate.cc embedded.h embedded.cc project.h project.cc labels.h labels.cc locks.h locks.cc posed_images.h wkb.h wkb.cc point_patches.h point_patches.cc
          posed_images.cc database.h colmap_export.h colmap_export.cc project_crs.h project_crs.cc point_descriptors.h point_descriptors.cc
          database.cc ${GEOLIFT_MIGRATIONS_CC}
  PUBLIC_DEPS geolift_core
  PRIVATE_DEPS PostgreSQL::PostgreSQL)
