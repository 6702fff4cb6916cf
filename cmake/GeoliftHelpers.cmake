# geolift_add_library(NAME SOURCES ... [PUBLIC_DEPS ...] [PRIVATE_DEPS ...])
#   One static library per source folder, named geolift_<NAME>, with the repository root on its include path
#   so that headers are included as "core/error.h", "sql/connection.h", ...
function(geolift_add_library NAME)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(geolift_${NAME} STATIC ${ARG_SOURCES})
  target_include_directories(geolift_${NAME} PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
  target_link_libraries(geolift_${NAME} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  geolift_set_warnings(geolift_${NAME})
endfunction()

# geolift_add_test(NAME SOURCES ... DEPS ... [LABELS ...] [OWN_MAIN])
#   One GoogleTest executable; every TEST in it is registered with CTest on its own. Without OWN_MAIN
#   it links gtest_main.
function(geolift_add_test NAME)
  if(NOT GEOLIFT_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(ARG "OWN_MAIN" "" "SOURCES;DEPS;LABELS" ${ARGN})
  add_executable(${NAME} ${ARG_SOURCES})
  target_link_libraries(${NAME} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gmock)
  if(NOT ARG_OWN_MAIN)
    target_link_libraries(${NAME} PRIVATE GTest::gtest_main)
  endif()
  target_compile_definitions(${NAME} PRIVATE
    GEOLIFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    GEOLIFT_BINARY_DIR="${PROJECT_BINARY_DIR}")
  geolift_set_warnings(${NAME})
  include(GoogleTest)
  gtest_discover_tests(${NAME} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${ARG_LABELS}")
endfunction()

function(geolift_set_warnings TARGET)
  target_compile_options(${TARGET} PRIVATE -Wall -Wextra -Wno-unused-parameter)
  if(GEOLIFT_WERROR)
    target_compile_options(${TARGET} PRIVATE -Werror)
  endif()
endfunction()
