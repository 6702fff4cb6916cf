# geolift_lift: procedural lifting of map features into 3D meshes (issue 4). Nothing here yet.
add_library(geolift_lift INTERFACE)
target_link_libraries(geolift_lift INTERFACE geolift_sql)
