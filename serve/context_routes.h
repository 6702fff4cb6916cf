// The context routes of geolift serve: posed images, their maps rendered on demand from the
// in-memory BVH, POST /render for a camera of the client's, what an image sees, the surface at a
// map point, and the model itself.
//   GET  /images                          posed images (name, size, centre), paged
//   GET  /images/{name}                   the camera file of one (core/camera_file.h)
//   GET  /images/{name}/context/{map}     map = depth|range|normals|labels|feature_ids, as
//                                         {map}.npy, {map}.png or {map}.tif (or ?f=npy|png|tif)
//   GET  /images/{name}/features          the features it sees, pixels and depths
//   POST /render                          camera JSON in, npz of the maps (?maps=depth,labels)
//   GET  /surface?x=&y=[&crs=EPSG:N]      height, label and feature of the top surface there
//   GET  /model.glb | /model.gltf | /model.city.json [?bbox=minx,miny,maxx,maxy]
#pragma once

#include <memory>

namespace httplib {
class Server;
}  // namespace httplib

namespace geolift::serve {

class ServeContext;

// Registers the routes on `http`; the returned object holds their state and must outlive `http`'s
// serving.
std::shared_ptr<void> AddContextRoutes(httplib::Server& http, ServeContext& context);

}  // namespace geolift::serve
