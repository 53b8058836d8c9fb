#include "geometry/anatomy/anatomy_export.h"

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <octomap/AbstractOcTree.h>
#include <octomap/ColorOcTree.h>
#include <octomap/OcTree.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "tests/support/test_data.h"

namespace sclera {
namespace {

// A posterior scan known by construction: a 40 × 30 grid at 50 µm, the ILM tilting gently from
// 0.30 to 0.32 mm deep across x, the RPE 0.40 mm below it, the window 1 mm deep.
constexpr std::int64_t kNx = 40, kNy = 30;
constexpr double kSpacing = 50e-6;
constexpr double kX0 = -1.0e-3, kY0 = -0.7e-3;
constexpr double kResolution = 50e-6;
constexpr std::int64_t kHoleI = 10, kHoleJ = 12;  // where the ILM is missing (WithHole)
constexpr std::int64_t kBlind = 5;                // columns i, j < kBlind not in view (Blind)

float Ilm(std::int64_t i) { return static_cast<float>(0.30e-3 + 0.02e-3 * i / (kNx - 1.0)); }
float Rpe(std::int64_t i) { return static_cast<float>(Ilm(i) + 0.40e-3); }

struct ScanSpec {
  bool hole = false;   // the ILM absent at (kHoleI, kHoleJ)
  bool blind = false;  // a corner outside the field of view
};

GeometricScan MakeScan(const ScanSpec& spec = {}) {
  GeometricScan scan;
  scan.grid = LateralGrid{kNx, kNy, kX0, kY0, kSpacing, kSpacing};
  const std::int64_t n = scan.grid.size();
  GeometricSurface ilm{"ilm", std::vector<float>(n)}, rpe{"rpe", std::vector<float>(n)};
  scan.in_view.assign(n, true);
  scan.bottom.assign(n, 1.0e-3f);
  for (std::int64_t j = 0; j < kNy; ++j) {
    for (std::int64_t i = 0; i < kNx; ++i) {
      const std::int64_t k = scan.grid.Index(i, j);
      ilm.z[k] = Ilm(i);
      rpe.z[k] = Rpe(i);
      if (spec.blind && i < kBlind && j < kBlind) scan.in_view[k] = false;
    }
  }
  if (spec.hole) ilm.z[scan.grid.Index(kHoleI, kHoleJ)] = std::nanf("");
  scan.surfaces = {ilm, rpe};
  return scan;
}

AnatomyModel MakeModel(const ScanSpec& spec = {}, bool build_octree = true) {
  AnatomyOptions options;
  options.resolution = kResolution;
  options.build_octree = build_octree;
  return AnatomyModel(MakeScan(spec), EyeKind::kPosterior, options);
}

// A point of column (i, j) at depth z in M (X_MA is the identity).
Eigen::Vector3d At(std::int64_t i, std::int64_t j, double z) {
  return {kX0 + i * kSpacing, kY0 + j * kSpacing, z};
}

// --- OctoMap files ---

TEST(WriteOcTreeFile, BinaryTreeReadsBackLeafForLeaf) {
  const AnatomyModel model = MakeModel();
  const std::filesystem::path file = test::TempDir("export_bt") / "anatomy.bt";
  WriteOcTreeFile(model, file);

  octomap::OcTree read(0.1);
  ASSERT_TRUE(read.readBinary(file.string()));
  const octomap::OcTree& tree = *model.octree();
  EXPECT_DOUBLE_EQ(read.getResolution(), kResolution);
  ASSERT_EQ(read.getNumLeafNodes(), tree.getNumLeafNodes());
  // Same leaves, in the same order, with the same occupancy.
  std::size_t occupied = 0, free = 0;
  auto r = read.begin_leafs();
  for (auto it = tree.begin_leafs(); it != tree.end_leafs(); ++it, ++r) {
    ASSERT_NE(r, read.end_leafs());
    ASSERT_EQ(r.getKey(), it.getKey());
    ASSERT_EQ(r.getDepth(), it.getDepth());
    const bool occ = tree.isNodeOccupied(*it);
    ASSERT_EQ(read.isNodeOccupied(*r), occ);
    (occ ? occupied : free) += 1;
  }
  EXPECT_GT(occupied, 0u);
  EXPECT_GT(free, 0u);
  // Retina is an obstacle, vitreous is free (AnatomyOptions::occupied's default).
  const octomap::OcTreeNode* retina =
      read.search(At(20, 15, 0.51e-3).x(), At(20, 15, 0.51e-3).y(), At(20, 15, 0.51e-3).z());
  const octomap::OcTreeNode* vitreous =
      read.search(At(20, 15, 0.125e-3).x(), At(20, 15, 0.125e-3).y(), 0.125e-3);
  ASSERT_NE(retina, nullptr);
  ASSERT_NE(vitreous, nullptr);
  EXPECT_TRUE(read.isNodeOccupied(retina));
  EXPECT_FALSE(read.isNodeOccupied(vitreous));
}

TEST(WriteOcTreeFile, ColourTreeKeepsEveryLeafsLabelAndColour) {
  const AnatomyModel model = MakeModel();
  const std::filesystem::path file = test::TempDir("export_ot") / "anatomy.ot";
  WriteOcTreeFile(model, file);

  std::unique_ptr<octomap::AbstractOcTree> abstract(octomap::AbstractOcTree::read(file.string()));
  ASSERT_NE(abstract, nullptr);
  const auto* read = dynamic_cast<const octomap::ColorOcTree*>(abstract.get());
  ASSERT_NE(read, nullptr) << "tree type " << abstract->getTreeType();
  const octomap::OcTree& tree = *model.octree();
  EXPECT_DOUBLE_EQ(read->getResolution(), kResolution);
  ASSERT_EQ(read->getNumLeafNodes(), tree.getNumLeafNodes());
  auto r = read->begin_leafs();
  for (auto it = tree.begin_leafs(); it != tree.end_leafs(); ++it, ++r) {
    ASSERT_NE(r, read->end_leafs());
    ASSERT_EQ(r.getKey(), it.getKey());
    ASSERT_EQ(r.getDepth(), it.getDepth());
    ASSERT_EQ(r->getLogOdds(), it->getLogOdds());
    const std::array<std::uint8_t, 3> rgb =
        TissueColour(AnatomyModel::DecodeLabel(r->getLogOdds()));
    ASSERT_EQ(r->getColor(), octomap::ColorOcTreeNode::Color(rgb[0], rgb[1], rgb[2]));
  }

  // Truth from construction: inside the retina band and in the vitreous above it.
  const Eigen::Vector3d p_retina = At(20, 15, 0.51e-3), p_vitreous = At(20, 15, 0.125e-3);
  ASSERT_EQ(model.LabelAt(p_retina), Tissue::kRetina);
  const octomap::ColorOcTreeNode* retina = read->search(p_retina.x(), p_retina.y(), p_retina.z());
  const octomap::ColorOcTreeNode* vitreous =
      read->search(p_vitreous.x(), p_vitreous.y(), p_vitreous.z());
  ASSERT_NE(retina, nullptr);
  ASSERT_NE(vitreous, nullptr);
  EXPECT_EQ(AnatomyModel::DecodeLabel(retina->getLogOdds()), Tissue::kRetina);
  EXPECT_EQ(AnatomyModel::DecodeLabel(vitreous->getLogOdds()), Tissue::kVitreous);
  const std::array<std::uint8_t, 3> red = TissueColour(Tissue::kRetina);
  EXPECT_EQ(retina->getColor(), octomap::ColorOcTreeNode::Color(red[0], red[1], red[2]));
  EXPECT_TRUE(read->isNodeOccupied(retina));
  EXPECT_FALSE(read->isNodeOccupied(vitreous));
}

TEST(WriteOcTreeFile, RejectsOtherExtensionsUnwritableFilesAndMissingTrees) {
  const AnatomyModel model = MakeModel();
  const std::filesystem::path dir = test::TempDir("export_bad");
  try {
    WriteOcTreeFile(model, dir / "anatomy.txt");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("anatomy.txt"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(".bt"), std::string::npos) << e.what();
  }
  EXPECT_THROW(WriteOcTreeFile(model, dir / "anatomy"), std::runtime_error);
  try {
    WriteOcTreeFile(model, dir / "missing" / "anatomy.bt");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("anatomy.bt"), std::string::npos) << e.what();
  }
  EXPECT_THROW(WriteOcTreeFile(model, dir / "missing" / "anatomy.ot"), std::runtime_error);
  // Upper case is the same format.
  WriteOcTreeFile(model, dir / "anatomy.BT");
  EXPECT_GT(std::filesystem::file_size(dir / "anatomy.BT"), 0u);
  EXPECT_THROW(WriteOcTreeFile(MakeModel({}, false), dir / "none.bt"), std::invalid_argument);
}

// --- PLY ---

struct Ply {
  std::string format;
  std::vector<std::string> comments, properties;
  std::int64_t vertices = -1, faces = -1;
  std::string body;  // the binary data after the header
};

Ply ReadPly(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  const std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  Ply ply;
  const std::string end = "end_header\n";
  const std::size_t at = all.find(end);
  if (all.rfind("ply\n", 0) != 0 || at == std::string::npos) return ply;
  std::istringstream header(all.substr(0, at));
  std::string line;
  while (std::getline(header, line)) {
    std::istringstream words(line);
    std::string word, what;
    words >> word;
    if (word == "format") ply.format = line;
    if (word == "comment") ply.comments.push_back(line);
    if (word == "property") ply.properties.push_back(line);
    if (word == "element") {
      std::int64_t count = 0;
      words >> what >> count;
      (what == "vertex" ? ply.vertices : ply.faces) = count;
    }
  }
  ply.body = all.substr(at + end.size());
  return ply;
}

std::uint32_t U32(const std::string& b, std::size_t at) {
  std::uint32_t v = 0;
  for (int k = 0; k < 4; ++k)
    v |= static_cast<std::uint32_t>(static_cast<std::uint8_t>(b[at + k])) << (8 * k);
  return v;
}

constexpr std::size_t kVertexBytes = 3 * 4 + 3, kFaceBytes = 1 + 3 * 4;

Eigen::Vector3d Vertex(const Ply& ply, std::int64_t v, std::array<std::uint8_t, 3>* rgb = nullptr) {
  const std::size_t at = static_cast<std::size_t>(v) * kVertexBytes;
  if (rgb != nullptr) {
    for (int c = 0; c < 3; ++c) (*rgb)[c] = static_cast<std::uint8_t>(ply.body[at + 12 + c]);
  }
  return {std::bit_cast<float>(U32(ply.body, at)), std::bit_cast<float>(U32(ply.body, at + 4)),
          std::bit_cast<float>(U32(ply.body, at + 8))};
}

std::array<std::int64_t, 3> Face(const Ply& ply, std::int64_t f) {
  const std::size_t at = static_cast<std::size_t>(ply.vertices) * kVertexBytes +
                         static_cast<std::size_t>(f) * kFaceBytes;
  EXPECT_EQ(ply.body[at], 3);
  return {static_cast<std::int32_t>(U32(ply.body, at + 1)),
          static_cast<std::int32_t>(U32(ply.body, at + 5)),
          static_cast<std::int32_t>(U32(ply.body, at + 9))};
}

TEST(WritePly, HeaderCountsAreTheGridsAndFacesPointUp) {
  const AnatomyModel model = MakeModel();
  const std::filesystem::path file = test::TempDir("export_ply") / "surfaces.ply";
  WritePly(model, file);
  const Ply ply = ReadPly(file);
  EXPECT_EQ(ply.format, "format binary_little_endian 1.0");
  const std::vector<std::string> properties = {"property float x",
                                               "property float y",
                                               "property float z",
                                               "property uchar red",
                                               "property uchar green",
                                               "property uchar blue",
                                               "property list uchar int vertex_indices"};
  EXPECT_EQ(ply.properties, properties);
  // Every node of both surfaces; two triangles per quad.
  constexpr std::int64_t kNodes = kNx * kNy, kQuads = (kNx - 1) * (kNy - 1);
  ASSERT_EQ(ply.vertices, 2 * kNodes);
  ASSERT_EQ(ply.faces, 2 * 2 * kQuads);
  ASSERT_EQ(ply.body.size(), ply.vertices * kVertexBytes + ply.faces * kFaceBytes);
  bool units = false, ilm = false, rpe = false;
  for (const std::string& c : ply.comments) {
    units = units || c.find("mm") != std::string::npos;
    ilm = ilm || c.find("ilm") != std::string::npos;
    rpe = rpe || c.find("rpe") != std::string::npos;
  }
  EXPECT_TRUE(units && ilm && rpe);
  // Each triangle joins neighbouring nodes of one surface and faces −z (up, toward the scanner).
  for (std::int64_t f = 0; f < ply.faces; ++f) {
    const std::array<std::int64_t, 3> v = Face(ply, f);
    for (std::int64_t k : v) ASSERT_TRUE(k >= 0 && k < ply.vertices);
    ASSERT_EQ(v[0] / kNodes, v[1] / kNodes);
    ASSERT_EQ(v[0] / kNodes, v[2] / kNodes);
    const Eigen::Vector3d a = Vertex(ply, v[0]), b = Vertex(ply, v[1]), c = Vertex(ply, v[2]);
    const double spacing_mm = kSpacing * 1e3;
    ASSERT_LE((b - a).head<2>().lpNorm<Eigen::Infinity>(), spacing_mm * 1.0001);
    ASSERT_LE((c - a).head<2>().lpNorm<Eigen::Infinity>(), spacing_mm * 1.0001);
    ASSERT_LT((b - a).cross(c - a).z(), 0.0) << "face " << f;
  }
}

TEST(WritePly, VerticesAreTheSurfacePointsInMmInTheCurrentFrame) {
  AnatomyModel model = MakeModel();
  const RigidTransform X_MnewM(RotZ(0.3) * RotX(0.1), Eigen::Vector3d(1e-3, -2e-3, 3e-3));
  model.Repose(X_MnewM);
  const std::filesystem::path file = test::TempDir("export_ply_pose") / "surfaces.ply";
  WritePly(model, file);
  const Ply ply = ReadPly(file);
  ASSERT_EQ(ply.vertices, 2 * kNx * kNy);
  for (const auto& [surface, i, j] :
       {std::array<std::int64_t, 3>{0, 0, 0}, {0, 7, 11}, {1, 39, 29}, {1, 23, 4}}) {
    const double z = surface == 0 ? Ilm(i) : Rpe(i);
    const Eigen::Vector3d expected_mm = X_MnewM * At(i, j, z) * 1e3;
    std::array<std::uint8_t, 3> rgb{};
    const Eigen::Vector3d got_mm = Vertex(ply, surface * kNx * kNy + j * kNx + i, &rgb);
    EXPECT_LT((got_mm - expected_mm).norm(), 1e-5) << surface << " " << i << " " << j;
    EXPECT_EQ(rgb, TissueColour(surface == 0 ? Tissue::kRetina : Tissue::kChoroid));
  }
}

TEST(WritePly, AMissingNodeTakesOneVertexAndFourTriangles) {
  const AnatomyModel model = MakeModel(ScanSpec{true, false});
  const std::filesystem::path file = test::TempDir("export_ply_hole") / "surfaces.ply";
  WritePly(model, file);
  const Ply ply = ReadPly(file);
  constexpr std::int64_t kNodes = kNx * kNy, kQuads = (kNx - 1) * (kNy - 1);
  // The four quads around the hole keep one triangle each (their three finite corners).
  EXPECT_EQ(ply.vertices, 2 * kNodes - 1);
  EXPECT_EQ(ply.faces, 2 * 2 * kQuads - 4);
  EXPECT_EQ(ply.body.size(), ply.vertices * kVertexBytes + ply.faces * kFaceBytes);
  // The ILM's vertices skip the hole: the one after (kHoleI − 1, kHoleJ) is (kHoleI + 1, kHoleJ).
  const std::int64_t before = kHoleJ * kNx + kHoleI - 1;
  EXPECT_LT((Vertex(ply, before + 1) - At(kHoleI + 1, kHoleJ, Ilm(kHoleI + 1)) * 1e3).norm(), 1e-5);
  // The lone triangles face up too.
  for (std::int64_t f = 0; f < ply.faces; ++f) {
    const std::array<std::int64_t, 3> v = Face(ply, f);
    for (std::int64_t k : v) ASSERT_TRUE(k >= 0 && k < ply.vertices);
    const Eigen::Vector3d a = Vertex(ply, v[0]), b = Vertex(ply, v[1]), c = Vertex(ply, v[2]);
    ASSERT_LT((b - a).cross(c - a).z(), 0.0) << "face " << f;
  }
  EXPECT_THROW(WritePly(model, file.parent_path() / "missing" / "s.ply"), std::runtime_error);
}

// --- pictures ---

cv::Vec3b Bgr(Tissue t) {
  const std::array<std::uint8_t, 3> rgb = TissueColour(t);
  return {rgb[2], rgb[1], rgb[0]};
}

TEST(WriteAnatomyPictures, BScansAndEnFaceShowTheLabelsWhereTheyAre) {
  const AnatomyModel model = MakeModel(ScanSpec{true, true});
  const std::filesystem::path dir = test::TempDir("export_pictures") / "pictures";
  const std::vector<std::filesystem::path> files = WriteAnatomyPictures(model, dir, 3);
  // Rows round((k + 1)·29 / 4): 7, 15 (14.5 rounds up), 22.
  const std::vector<std::filesystem::path> expected = {
      dir / "labels_bscan_7.png", dir / "labels_bscan_15.png", dir / "labels_bscan_22.png",
      dir / "labels_enface.png"};
  ASSERT_EQ(files, expected);

  // 40 columns at ⌈600 / 40⌉ = 15 px each; a pixel is 50/15 µm.
  constexpr int kWidth = 600;
  const double pixel = kSpacing / 15.0;
  // The section spans the surfaces' depths 0.30 … 0.72 mm widened by 10 % each side.
  const double z_lo = Ilm(0) - 0.1 * (Rpe(kNx - 1) - Ilm(0));
  const double z_hi = Rpe(kNx - 1) + 0.1 * (Rpe(kNx - 1) - Ilm(0));
  const int section = static_cast<int>(std::lround((z_hi - z_lo) / pixel));
  for (int k = 0; k < 3; ++k) {
    const cv::Mat image = cv::imread(files[k].string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(image.empty()) << files[k];
    EXPECT_EQ(image.cols, kWidth);
    EXPECT_GT(image.rows, section + 40);  // the section, then title, legend and scale bar
    EXPECT_LT(image.rows, section + 200);
    // Down the middle column: vitreous above the ILM (≤ 0.32 mm), retina, choroid below the RPE
    // (≥ 0.70 mm); rows at depth z_lo + (r + ½)·pixel.
    const int u = kWidth / 2;
    const auto row_at = [&](double z) { return static_cast<int>((z - z_lo) / pixel); };
    EXPECT_EQ(image.at<cv::Vec3b>(row_at(0.27e-3), u), Bgr(Tissue::kVitreous));
    EXPECT_EQ(image.at<cv::Vec3b>(row_at(0.51e-3), u), Bgr(Tissue::kRetina));
    EXPECT_EQ(image.at<cv::Vec3b>(row_at(0.75e-3), u), Bgr(Tissue::kChoroid));
  }

  const cv::Mat enface = cv::imread(files[3].string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(enface.empty());
  EXPECT_EQ(enface.cols, kWidth);
  EXPECT_GT(enface.rows, static_cast<int>(kNy) * 15 + 40);
  const auto node = [&](std::int64_t i, std::int64_t j) {
    return enface.at<cv::Vec3b>(static_cast<int>(j * 15 + 7), static_cast<int>(i * 15 + 7));
  };
  // From above a tool meets the retina (through the vitreous), except where the scan did not
  // look (the blind corner) or the ILM is missing (nothing known below the window's top).
  EXPECT_EQ(node(25, 10), Bgr(Tissue::kRetina));
  EXPECT_EQ(node(30, 27), Bgr(Tissue::kRetina));
  EXPECT_EQ(node(2, 2), Bgr(Tissue::kUnknown));
  EXPECT_EQ(node(kHoleI, kHoleJ), Bgr(Tissue::kUnknown));

  EXPECT_THROW(WriteAnatomyPictures(model, dir, -1), std::invalid_argument);
  // A folder where a file is cannot be created.
  { std::ofstream(dir / "file") << "x"; }
  EXPECT_THROW(WriteAnatomyPictures(model, dir / "file" / "sub", 1), std::runtime_error);
}

}  // namespace
}  // namespace sclera
