#pragma once

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "geometry/anatomy/anatomy_model.h"

namespace sclera {

/// Writes the model's occupancy tree (AnatomyModel::octree) for octovis and other OctoMap tools,
/// in the scan's original M (the tree does not follow Repose; X_MScan says where it is now) at
/// the tree's resolution; OctoMap files are in metres.
///  - `.bt`: the tree's binary occupancy (writeBinaryConst: the tree as it is, neither pruned
///    nor thresholded), every leaf occupied or free as `options().occupied` made it. The label
///    does not survive (a `.bt` holds one bit per leaf).
///  - `.ot`: an octomap::ColorOcTree with one node per leaf of the model's tree, at the leaf's
///    own depth, holding the leaf's log-odds (so AnatomyModel::DecodeLabel gives its label back)
///    and the label's colour (TissueColour); inner nodes hold the largest log-odds and the mean
///    colour of their children. Free leaves (fluid) are included: octovis can hide free space.
/// The extension is matched without regard to case.
/// @throws std::invalid_argument when the model has no occupancy tree (build_octree false).
/// @throws std::runtime_error naming the file for any other extension, or when it cannot be
///         written.
void WriteOcTreeFile(const AnatomyModel& model, const std::filesystem::path& file);

/// Writes every geometric surface of `model.scan()` as a triangle mesh with vertex colours, as
/// binary little-endian PLY (MeshLab, CloudCompare, Blender). Coordinates are in mm, in the
/// model's current M (X_MScan · X_MA · (x_A, y_A, z_A)); a header comment says so and names each
/// surface with its tissue and its ranges of vertices and faces.
///
/// Each grid node where a surface is finite becomes one vertex (surfaces in the scan's order,
/// nodes in grid order, i fastest, absent nodes skipped), coloured by the tissue the surface
/// bounds: cornea_anterior and cornea_posterior → cornea, iris_* → iris, lens_* → capsule,
/// ilm → retina, rpe → choroid (the RPE's inner boundary is the choroid's top in the model, and
/// so ILM and RPE differ in colour); any other label → unknown. Each grid quad with four finite
/// corners gives two triangles (split along its (i, j)–(i+1, j+1) diagonal), one with exactly
/// three finite corners gives one; triangles face up, toward −z_A (the scanner).
/// @throws std::invalid_argument naming the file and surface for a surface whose size is not
///         the grid's.
/// @throws std::runtime_error naming the file when it cannot be written.
void WritePly(const AnatomyModel& model, const std::filesystem::path& file);

/// Writes PNG pictures of the model's labels for a person to look at, into `dir` (created when
/// missing), and returns the files written (B-scans first, then the en-face view).
///  - `labels_bscan_<j>.png` for `bscans` B-scans, grid rows j = round((k + 1)·(ny − 1) /
///    (bscans + 1)), k = 0 … bscans − 1 (evenly spaced, edges left out; repeated rows written
///    once): the plane y_A = y_j, x_A to the right, z_A down, each sample coloured by
///    model.LabelAt of the point (in the current M). Columns are the grid's nodes; depth is
///    sampled at about the model's resolution over the depth range of all surfaces widened by
///    10 % of it on each side (z_lo … z_hi).
///  - `labels_enface.png`: the grid seen from above (x_A to the right, y_A down), each node
///    coloured by the first label that is not free met going down its column from the top of
///    the scan's window (z_A = 0): the tissue a tool coming from above would meet first. Surface
///    depths are tested exactly, the rest at steps of the model's resolution.
/// Every picture is drawn at its physical aspect ratio, ⌈600 / nx⌉ pixels per grid column (so
/// nx·⌈600 / nx⌉ pixels wide), the section at the top (a B-scan's is round((z_hi − z_lo) / p)
/// pixels tall, p = dx / ⌈600 / nx⌉) and below it a strip with a title, a legend of the labels
/// present (each name in its colour) and a scale bar in mm. The en-face view marks the
/// B-scans' rows with ticks at its edges.
/// @throws std::invalid_argument for bscans < 0.
/// @throws std::runtime_error naming the folder or file when it cannot be created or written.
std::vector<std::filesystem::path> WriteAnatomyPictures(const AnatomyModel& model,
                                                        const std::filesystem::path& dir,
                                                        int bscans = 3);

/// What a plan draws over the pictures, in the model's current M: the tool tip's path (a
/// polyline; on a B-scan its projection onto the section's plane) and named points.
struct PictureOverlay {
  std::vector<Eigen::Vector3d> path_M;
  std::vector<std::pair<Eigen::Vector3d, std::string>> points_M;
};
/// How WriteAnatomyPictures draws: `bscans` evenly spaced B-scans and one through the grid row
/// nearest each of `rows_through_M`, files named `<prefix>_bscan_<j>.png` and (with `enface`)
/// `<prefix>_enface.png`, with the overlay drawn on every picture (each point named, names
/// alternately above and below their points).
struct PictureOptions {
  int bscans = 3;
  bool enface = true;  ///< the en-face view too
  std::string prefix = "labels";
  std::vector<Eigen::Vector3d> rows_through_M;
  PictureOverlay overlay;
};
/// The same pictures with the options' rows, names and overlay.
std::vector<std::filesystem::path> WriteAnatomyPictures(const AnatomyModel& model,
                                                        const std::filesystem::path& dir,
                                                        const PictureOptions& options);

/// A section of the model in any plane, with lines drawn in it: the plane through `p_M_centre`
/// spanned by `u_M` (to the right) and `v_M` (down), `width` × `height` [m] about the centre,
/// sampled every `pixel` [m] (LabelAt in the model's current M). `lines_M` are polylines drawn in
/// white over the labels, `points_M` named points (both projected onto the plane), and the
/// picture carries the title, a legend of the labels present and a scale bar, at its physical
/// aspect ratio, as WriteAnatomyPictures' pictures.
struct SectionDrawing {
  std::vector<std::vector<Eigen::Vector3d>> lines_M;
  std::vector<std::pair<Eigen::Vector3d, std::string>> points_M;
};
/// @throws std::invalid_argument for u_M and v_M not orthonormal, or a size or pixel that is not
///         positive or leaves fewer than 2 or more than 4096 samples along a side.
/// @throws std::runtime_error naming the file when it cannot be written.
void WriteSectionPicture(const AnatomyModel& model, const std::filesystem::path& file,
                         const Eigen::Vector3d& p_M_centre, const Eigen::Vector3d& u_M,
                         const Eigen::Vector3d& v_M, double width, double height, double pixel,
                         const SectionDrawing& drawing, const std::string& title);

}  // namespace sclera
