// Reference driver: runs PCL's own descriptor classes on raw binary arrays written by
// make_fixtures.py, so that microtopo's numba descriptors can be checked against real PCL.
//
// It only calls PCL's public API (NormalEstimation, PFHEstimation, FPFHEstimation,
// SHOTEstimation, ShapeContext3DEstimation) and writes their outputs unchanged.
//
// Usage:
//   pcl_reference version
//   pcl_reference normals  DIR NORMAL_RADIUS VX VY VZ
//       reads  DIR/points.f32   (N x 3 float32, row-major)
//       writes DIR/normals_out.f32 (N x 4: nx ny nz curvature), oriented toward (VX, VY, VZ)
//   pcl_reference describe DIR RADIUS SC_MIN_RADIUS SC_DENSITY_RADIUS
//       reads  DIR/points.f32, DIR/normals.f32 (N x 3), DIR/queries.i32 (Q int32)
//       writes DIR/pfh.f32 (Q x 125), fpfh.f32 (Q x 33), spfh.f32 (Q x 33),
//              shot.f32 (Q x 352), shot_rf.f32 (Q x 9), sc.f32 (Q x 1980),
//              sc_rf.f32 (Q x 9, as PCL returns it), sc_xaxis.f32 (Q x 3, see below)
//
// All features use the query points as indices and the whole cloud as search surface.
//
// sc_xaxis: PCL 1.13's ShapeContext3DEstimation draws a random x-axis per query point from its
// own std::mt19937 seeded with 12345 and std::uniform_real_distribution<float>(0, 1) (three draws
// per query, in query order), makes it orthogonal to the normal of the query's nearest neighbour
// and returns rf as zeros. The driver draws the same sequence from an identically seeded
// generator of its own and applies the documented orthogonalisation, so the fixture can record
// the azimuth origin PCL used. make_fixtures.py checks this reconstruction against PCL's output.

#include <pcl/features/3dsc.h>
#include <pcl/features/fpfh.h>
#include <pcl/features/normal_3d.h>
#include <pcl/features/pfh.h>
#include <pcl/features/shot.h>
#include <pcl/pcl_config.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/search/kdtree.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

template <typename T>
std::vector<T> read_raw(const std::string &path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw std::runtime_error("cannot open " + path);
  const std::streamsize size = in.tellg();
  if (size % static_cast<std::streamsize>(sizeof(T)) != 0)
    throw std::runtime_error("bad size of " + path);
  std::vector<T> data(static_cast<std::size_t>(size) / sizeof(T));
  in.seekg(0);
  in.read(reinterpret_cast<char *>(data.data()), size);
  return data;
}

void write_raw(const std::string &path, const std::vector<float> &data) {
  std::ofstream out(path, std::ios::binary);
  if (!out) throw std::runtime_error("cannot write " + path);
  out.write(reinterpret_cast<const char *>(data.data()),
            static_cast<std::streamsize>(data.size() * sizeof(float)));
}

pcl::PointCloud<pcl::PointXYZ>::Ptr read_points(const std::string &dir) {
  const auto xyz = read_raw<float>(dir + "/points.f32");
  if (xyz.size() % 3 != 0) throw std::runtime_error("points.f32 is not N x 3");
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->resize(xyz.size() / 3);
  bool dense = true;
  for (std::size_t i = 0; i < cloud->size(); ++i) {
    auto &p = (*cloud)[i];
    p.x = xyz[3 * i];
    p.y = xyz[3 * i + 1];
    p.z = xyz[3 * i + 2];
    dense = dense && std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z);
  }
  cloud->width = static_cast<std::uint32_t>(cloud->size());
  cloud->height = 1;
  cloud->is_dense = dense;
  return cloud;
}

int run_normals(const std::string &dir, double normal_radius, float vx, float vy, float vz) {
  const auto cloud = read_points(dir);
  pcl::PointCloud<pcl::Normal> normals;
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
  ne.setInputCloud(cloud);
  ne.setSearchMethod(pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>));
  ne.setRadiusSearch(normal_radius);
  ne.setViewPoint(vx, vy, vz);
  ne.compute(normals);
  std::vector<float> out;
  out.reserve(4 * normals.size());
  for (const auto &n : normals) {
    out.push_back(n.normal_x);
    out.push_back(n.normal_y);
    out.push_back(n.normal_z);
    out.push_back(n.curvature);
  }
  write_raw(dir + "/normals_out.f32", out);
  return 0;
}

int run_describe(const std::string &dir, double radius, double sc_min_radius, double sc_density_radius) {
  const auto cloud = read_points(dir);
  const auto nxyz = read_raw<float>(dir + "/normals.f32");
  if (nxyz.size() != 3 * cloud->size()) throw std::runtime_error("normals.f32 is not N x 3");
  pcl::PointCloud<pcl::Normal>::Ptr normals(new pcl::PointCloud<pcl::Normal>);
  normals->resize(cloud->size());
  for (std::size_t i = 0; i < cloud->size(); ++i) {
    auto &n = (*normals)[i];
    n.normal_x = nxyz[3 * i];
    n.normal_y = nxyz[3 * i + 1];
    n.normal_z = nxyz[3 * i + 2];
    n.curvature = 0.0f;
  }
  normals->width = static_cast<std::uint32_t>(normals->size());
  normals->height = 1;
  const auto q32 = read_raw<std::int32_t>(dir + "/queries.i32");
  pcl::IndicesPtr queries(new pcl::Indices(q32.begin(), q32.end()));
  const std::size_t nq = queries->size();

  auto make_tree = [] {
    return pcl::search::KdTree<pcl::PointXYZ>::Ptr(new pcl::search::KdTree<pcl::PointXYZ>);
  };

  // PFH (125)
  {
    pcl::PFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::PFHSignature125> est;
    est.setInputCloud(cloud);
    est.setInputNormals(normals);
    est.setIndices(queries);
    est.setSearchMethod(make_tree());
    est.setRadiusSearch(radius);
    pcl::PointCloud<pcl::PFHSignature125> out;
    est.compute(out);
    std::vector<float> flat;
    for (const auto &h : out) flat.insert(flat.end(), h.histogram, h.histogram + 125);
    write_raw(dir + "/pfh.f32", flat);
  }

  // FPFH (33) and the SPFH of each query point (same class, public computePointSPFHSignature)
  {
    pcl::FPFHEstimation<pcl::PointXYZ, pcl::Normal, pcl::FPFHSignature33> est;
    est.setInputCloud(cloud);
    est.setInputNormals(normals);
    est.setIndices(queries);
    est.setSearchMethod(make_tree());
    est.setRadiusSearch(radius);
    pcl::PointCloud<pcl::FPFHSignature33> out;
    est.compute(out);
    std::vector<float> flat;
    for (const auto &h : out) flat.insert(flat.end(), h.histogram, h.histogram + 33);
    write_raw(dir + "/fpfh.f32", flat);

    auto tree = make_tree();
    tree->setInputCloud(cloud);
    Eigen::MatrixXf h1 = Eigen::MatrixXf::Zero(static_cast<Eigen::Index>(nq), 11);
    Eigen::MatrixXf h2 = Eigen::MatrixXf::Zero(static_cast<Eigen::Index>(nq), 11);
    Eigen::MatrixXf h3 = Eigen::MatrixXf::Zero(static_cast<Eigen::Index>(nq), 11);
    pcl::Indices nn;
    std::vector<float> d2;
    for (std::size_t i = 0; i < nq; ++i) {
      tree->radiusSearch((*queries)[i], radius, nn, d2);
      est.computePointSPFHSignature(*cloud, *normals, (*queries)[i], static_cast<int>(i), nn, h1, h2, h3);
    }
    std::vector<float> spfh;
    for (std::size_t i = 0; i < nq; ++i) {
      const auto r = static_cast<Eigen::Index>(i);
      for (Eigen::Index b = 0; b < 11; ++b) spfh.push_back(h1(r, b));
      for (Eigen::Index b = 0; b < 11; ++b) spfh.push_back(h2(r, b));
      for (Eigen::Index b = 0; b < 11; ++b) spfh.push_back(h3(r, b));
    }
    write_raw(dir + "/spfh.f32", spfh);
  }

  // SHOT (352) with its local reference frame (LRF radius = search radius, PCL's default)
  {
    pcl::SHOTEstimation<pcl::PointXYZ, pcl::Normal, pcl::SHOT352> est;
    est.setInputCloud(cloud);
    est.setInputNormals(normals);
    est.setIndices(queries);
    est.setSearchMethod(make_tree());
    est.setRadiusSearch(radius);
    pcl::PointCloud<pcl::SHOT352> out;
    est.compute(out);
    std::vector<float> flat, rf;
    for (const auto &h : out) {
      flat.insert(flat.end(), h.descriptor, h.descriptor + 352);
      rf.insert(rf.end(), h.rf, h.rf + 9);
    }
    write_raw(dir + "/shot.f32", flat);
    write_raw(dir + "/shot_rf.f32", rf);
  }

  // 3D Shape Context (1980)
  {
    pcl::ShapeContext3DEstimation<pcl::PointXYZ, pcl::Normal, pcl::ShapeContext1980> est;
    est.setInputCloud(cloud);
    est.setInputNormals(normals);
    est.setIndices(queries);
    est.setSearchMethod(make_tree());
    est.setRadiusSearch(radius);
    est.setMinimalRadius(sc_min_radius);
    est.setPointDensityRadius(sc_density_radius);
    pcl::PointCloud<pcl::ShapeContext1980> out;
    est.compute(out);
    std::vector<float> flat, rf;
    for (const auto &h : out) {
      flat.insert(flat.end(), h.descriptor, h.descriptor + 1980);
      rf.insert(rf.end(), h.rf, h.rf + 9);
    }
    write_raw(dir + "/sc.f32", flat);
    write_raw(dir + "/sc_rf.f32", rf);

    // The x-axis PCL drew (see the header comment). Queries with no neighbour or a non-finite
    // nearest normal draw nothing in PCL; they get NaN here.
    std::mt19937 gen(12345u);
    std::uniform_real_distribution<float> uni(0.0f, 1.0f);
    auto tree = make_tree();
    tree->setInputCloud(cloud);
    pcl::Indices nn;
    std::vector<float> d2;
    std::vector<float> xaxis;
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (std::size_t i = 0; i < nq; ++i) {
      if (!pcl::isFinite((*cloud)[(*queries)[i]]) ||
          tree->radiusSearch((*queries)[i], radius, nn, d2) == 0) {
        xaxis.insert(xaxis.end(), {nan, nan, nan});
        continue;
      }
      const auto nearest = nn[std::distance(d2.begin(), std::min_element(d2.begin(), d2.end()))];
      const auto &nrm = (*normals)[nearest];
      if (!pcl::isNormalFinite(nrm)) {
        xaxis.insert(xaxis.end(), {nan, nan, nan});
        continue;
      }
      const Eigen::Vector3f n(nrm.normal_x, nrm.normal_y, nrm.normal_z);
      Eigen::Vector3f x;
      x[0] = uni(gen);
      x[1] = uni(gen);
      x[2] = uni(gen);
      const float tiny = std::numeric_limits<float>::min();
      if (std::abs(n[2]) > tiny)
        x[2] = -(n[0] * x[0] + n[1] * x[1]) / n[2];
      else if (std::abs(n[1]) > tiny)
        x[1] = -(n[0] * x[0] + n[2] * x[2]) / n[1];
      else if (std::abs(n[0]) > tiny)
        x[0] = -(n[1] * x[1] + n[2] * x[2]) / n[0];
      x.normalize();
      xaxis.insert(xaxis.end(), {x[0], x[1], x[2]});
    }
    write_raw(dir + "/sc_xaxis.f32", xaxis);
  }
  return 0;
}

void usage() {
  std::cerr << "usage: pcl_reference version\n"
               "       pcl_reference normals DIR NORMAL_RADIUS VX VY VZ\n"
               "       pcl_reference describe DIR RADIUS SC_MIN_RADIUS SC_DENSITY_RADIUS\n";
}

}  // namespace

int main(int argc, char **argv) {
  try {
    const std::string cmd = argc > 1 ? argv[1] : "";
    if (cmd == "version" && argc == 2) {
      std::cout << PCL_VERSION_PRETTY << "\n";
      return 0;
    }
    if (cmd == "normals" && argc == 7)
      return run_normals(argv[2], std::stod(argv[3]), std::stof(argv[4]), std::stof(argv[5]),
                         std::stof(argv[6]));
    if (cmd == "describe" && argc == 6)
      return run_describe(argv[2], std::stod(argv[3]), std::stod(argv[4]), std::stod(argv[5]));
    usage();
    return 2;
  } catch (const std::exception &e) {
    std::cerr << "pcl_reference: " << e.what() << "\n";
    return 1;
  }
}
