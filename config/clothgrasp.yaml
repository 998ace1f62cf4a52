# clothgrasp_ros parameters, one section per node (ROS 2 --params-file format).
#
#   clothgrasp_bringup --ros-args --params-file config/clothgrasp.yaml -p path:=/data/frames
#   keypart_node --ros-args --params-file config/clothgrasp.yaml
#   clothgrasp detect --config config/clothgrasp.yaml frame.pcd      (the offline command reads /** too)
#
# Each node declares its parameters with a description and a range
# (`ros2 param describe /keypart_node entropy_bins`); values here override the
# defaults in the code, and a value out of range, of the wrong type or a key no
# node knows stops the node at start-up with the file and the parameter named.
# Doubles need a decimal point (5.0, not 5).

# Detector parameters, shared by keypart_node, wrinkle_node and grasp_node (each
# node uses those of its stages; the values are GraspDetectorConfig's defaults,
# clothgrasp_ros/perception/config.py, and a test keeps them equal).  Change one
# here to change it for the whole graph and for `clothgrasp detect --config`.
/**:
  ros__parameters:
    # -- 1. garment segmentation: keypart_node, wrinkle_node
    # RANSAC inlier distance of the table plane (m) [0.001 - 0.1]
    table_distance: 0.012
    # height above the table from which a point belongs to the garment (m) [0.0 - 0.2]
    min_height: 0.0035
    # smallest garment area kept (pixels) [0 - 307200]
    min_garment_area_px: 1500
    # segment by colour against the table as well as by height (false: height alone)
    segmentation_colour: true
    # mask the key-part and wrinkle stages work on: raised (what stands above the table, its components mostly off the outline dropped; the bundled model's) or outline (the whole garment by height and colour) [one of: outline, raised]
    stage_mask: raised
    # height above the table from which a pixel seeds the garment (m) [0.0 - 0.2]
    seed_height: 0.006
    # colour evidence (1 = garment colour) from which a pixel is garment-like [0.0 - 10.0]
    colour_weak: 0.7
    # colour evidence from which a pixel seeds the garment [0.0 - 10.0]
    colour_strong: 1.5
    # -- 2. surface normals: keypart_node, wrinkle_node
    # half-side of the NaN-aware box mean before the image-space normals (pixels) [0 - 15]
    normal_smoothing_px: 2
    # pixel offset of the central differences of the normals [1 - 10]
    normal_step_px: 2
    # -- 3-7. key-part detector (paper: stages 3-7 below) and its model: keypart_node
    # key-part detector: net (a small fully convolutional network labelling every pixel: the net_ parameters), paper (the paper's orientation entropy, active contours, VFH and k-NN: the entropy to classifier parameters), another detector's name, or package.module:Class for a detector of one's own
    keypart_detector: net
    # the key-part detector's model file (paper: a k-NN model .npz; net: an .onnx net); empty: the model bundled with the package
    model_path: ""
    # net: least mean probability of its class over a key-part region for a detection (lower: more detections, more false ones) [0.0 - 1.0]
    net_min_confidence: 0.6
    # net: smallest key-part region kept (pixels of a 640 x 480 frame with the table 1 m from the camera: the same area on the table at other distances and resolutions) [0 - 307200]
    net_min_area_px: 3000
    # net: what a key-part region is: class (connected pixels whose most probable class is one key-part class) or keypart (connected pixels whose key-part classes together outweigh the table and the garment, labelled by the largest of them) [one of: class, keypart]
    net_region: keypart
    # net: how the answer of a net with a garment head (the whole garment's class) is used: label (the key part is the one of the most probable garment), reject (no detection when a textile is the most probable), both, or regions (the regions alone; a net without the head is always read so) [one of: regions, label, reject, both]
    net_garment_head: reject
    # net with a garment head: where no region passes net_min_confidence and net_min_area_px, a garment (shirt, t-shirt, pants) the head gives at least this probability takes its key part's most confident region from net_fallback_min_confidence and net_fallback_min_area_px; 0: off [0.0 - 1.0]
    net_fallback_garment: 0.7
    # net: least mean probability over the fallback's region (as net_min_confidence) [0.0 - 1.0]
    net_fallback_min_confidence: 0.4
    # net: smallest region the fallback takes (pixels of a 640 x 480 frame with the table 1 m from the camera, as net_min_area_px) [0 - 307200]
    net_fallback_min_area_px: 1500
    # -- 3. orientation entropy (64 x 64 bins in the paper): keypart_node
    # half-side of the square entropy window (pixels) [1 - 31]
    entropy_radius_px: 6
    # bins per angle of the (inclination, azimuth) histogram [2 - 256]
    entropy_bins: 64
    # compute the entropy on every n-th pixel (1 = every pixel) [1 - 8]
    entropy_stride: 2
    # -- 4. key-part candidates (entropy maxima): keypart_node
    # smallest distance between two key-part candidates (pixels) [1 - 200]
    candidate_min_distance_px: 25
    # most key-part candidates examined per frame [1 - 100]
    max_candidates: 8
    # candidates at the centroids of the largest interior holes of the garment mask (neck openings), examined before the entropy maxima; 0: the paper's entropy maxima only [0 - 20]
    hole_candidates: 4
    # smallest garment-mask hole that gives a candidate (pixels) [1 - 307200]
    hole_min_area_px: 300
    # narrow gaps of the garment mask (what a closing of this half-side adds: the waist opening) are openings too: candidates and shape features; 0: holes only [0 - 30]
    opening_gap_px: 7
    # which recognised candidate is the key part: openings (a candidate at a garment-mask opening first, then the most k-NN votes) or votes (the most votes, then the smallest mean neighbour distance) [one of: openings, votes]
    candidate_priority: openings
    # -- 5. active contour around each candidate: keypart_node
    # region around a candidate: snake (active contour) [one of: snake]
    contour_method: snake
    # radius of the initial contour and half-size of its crop (pixels) [5 - 200]
    contour_radius_px: 45
    # a candidate on a garment-mask opening whose equivalent radius times this exceeds contour_radius_px gets a contour of that radius, so that it reaches the band around a large opening (0: off) [0.0 - 5.0]
    opening_contour_scale: 1.5
    # after a neck is recognised, add a ring of this width around the opening its contour encloses, so the key-part mask holds the opening as a hole (0: off) [0 - 100]
    neck_ring_px: 10
    # after a waist is recognised, extend its region along the waist opening to the whole waistband (else the snake's region)
    waist_band_extend: true
    # -- 6. VFH descriptor of the region: keypart_node
    # voxel-grid leaf size before the VFH descriptor (m) [0.0005 - 0.1]
    voxel_leaf_size: 0.005
    # radius of the patch normals of the descriptor (m) [0.002 - 0.2]
    descriptor_normal_radius: 0.015
    # key-part descriptor: vfh (PCL VFH, 308 bins, the paper's), vfh+shape (VFH times descriptor_vfh_weight, then 5 region shape features: opening area and elongation, prominence, outline fraction, area) or vfh+shape+context (vfh+shape, then 16 context features: the extent, circularity and band height profile of the opening under the region, the garment's area, extents and solidity) [one of: vfh, vfh+shape, vfh+shape+context]
    descriptor: vfh+shape+context
    # weight of the VFH bins in the vfh+shape and vfh+shape+context descriptors [0.0 - 10.0]
    descriptor_vfh_weight: 1.0
    # -- 7. k-NN classifier (k = 10 in the paper): keypart_node
    # neighbours of the k-NN vote of a model trained with this config (clothgrasp train); a model file keeps the k it was trained with [1 - 100]
    knn_k: 10
    # when no candidate is recognised (each one's k-NN majority is none), the candidate with the most votes for one key part is taken if it has at least this many; 0: off (no detection: the bundled model, trained with textiles, rejects them only so) [0 - 100]
    fallback_min_votes: 0
    # -- 8. multiscale Frangi vesselness of the depth image: wrinkle_node
    # Gaussian scales of the Frangi filter (pixels) [0.5 - 20.0]
    frangi_sigmas: [2.0, 3.0, 4.0, 5.0]
    # Frangi plate-sensitivity alpha [0.01 - 10.0]
    frangi_alpha: 0.5
    # Frangi blob-sensitivity beta [0.01 - 10.0]
    frangi_beta: 0.5
    # Frangi structure-sensitivity gamma; 0: half the largest Hessian norm of the first scale (scikit-image's default) [0.0 - 1000000.0]
    frangi_gamma: 0.0
    # the depth image is averaged over blocks of this many pixels a side before the Frangi filter, which runs at the sigmas divided by it, and its response is interpolated back (2: a quarter of the work, the grasp points as good); 1: the full-resolution filter (scikit-image's values) [1 - 4]
    frangi_downsample: 2
    # depth units fed to the vesselness filter per metre (1000: mm) [1.0 - 100000.0]
    depth_scale: 1000.0
    # -- 9. wrinkle candidates (vesselness maxima): wrinkle_node
    # smallest distance between two wrinkle candidates (pixels) [1 - 100]
    wrinkle_min_distance_px: 6
    # most wrinkle candidates per frame [1 - 5000]
    max_wrinkles: 200
    # wrinkle candidates have at least this fraction of the largest vesselness [0.0 - 1.0]
    wrinkle_threshold_rel: 0.05
    # -- 10. roughness index: wrinkle_node
    # histogram bins of the vesselness entropy (roughness) [2 - 1024]
    roughness_bins: 64
    # -- 11. grasp selection (Algorithms 2 and 3): grasp_node
    # grasp selection: paper (Algorithms 2/3 on the wrinkle candidates) or improved (points from the neck opening's frame / the waistband's inset ends, the paper's rule where that geometry is missing) [one of: improved, paper]
    grasp_method: improved
    # width of the ring around the key part where grasp candidates are taken (pixels) [1 - 200]
    ring_px: 20
    # grasp points lie at least this far inside the garment's outer outline (pixels; 12, the least that keeps them 10 px inside the labelled garment on the tuning scenes; less moves them less off a key part on the garment's edge, such as a shirt's neckline) [0 - 50]
    grasp_margin_px: 12
    # where an improved grasp point off the garment (or inside its margin) goes: nearest_candidate (the nearest wrinkle candidate on it) or nearest_pixel (the nearest pixel on it, the least move) [one of: nearest_candidate, nearest_pixel]
    grasp_inside: nearest_pixel

replay_node:
  ros__parameters:
    # PCD file, folder of *.pcd files, or glob pattern, played in file-name order; or a rosbag2
    # bag (folder with metadata.yaml, .mcap or .db3 file), played at its recorded timing.
    # Empty here: give it on the command line, e.g. -p path:=/data/frames
    # (clothgrasp_bringup starts replay_node only when a path is given).
    path: ""
    # PCD frames per second (0.01 - 100). Files are decoded once and cached, so this is cheap.
    rate_hz: 5.0
    # Bag playback speed (0.01 - 100): 1.0 the recorded timing, 2.0 twice as fast.
    bag_rate: 1.0
    # The bag's PointCloud2 topic to play (read-only); empty: cloud_topic when the bag has it,
    # else its only PointCloud2 topic.
    bag_cloud_topic: ""
    # Start again at the first file (or bag message) after the last one; a bag's later passes
    # get later stamps.
    loop: true
    # frame_id of every header published from PCD files (camera optical frame: x right, y down,
    # z forward); a bag keeps its recorded headers.
    frame_id: camera_rgb_optical_frame
    # Topics (read-only: set at start-up). Same names as an OpenNI / Kinect driver.
    cloud_topic: /camera/depth_registered/points
    rgb_topic: /camera/rgb/image_raw
    depth_topic: /camera/depth_registered/image_raw
    camera_info_topic: /camera/rgb/camera_info
    # Also publish the rgb8 and 32FC1 depth images and the CameraInfo.
    publish_images: true
    # Decoded frames kept in memory (about 7 MB each at 640 x 480); 0 = decode every time.
    cache_frames: 64

keypart_node:
  ros__parameters:
    # Input organized PointCloud2 (x y z [rgb]), read-only; remapping (-r) works too.
    cloud_topic: /camera/depth_registered/points
    # Process at most this many frames per second (0: every frame the node can take). Frames are
    # chosen by their stamps (the first of each 1/rate s slot), so keypart_node and wrinkle_node
    # with the same value pick the same frames, also in separate processes [0.0 - 1000.0].
    max_rate_hz: 0.0
    # Also publish clothgrasp/debug/entropy (32FC1) and clothgrasp/debug/candidates (rgb8 overlay).
    debug: false
    # The cloud subscription's reliability follows the camera's publisher (reliable unless it is
    # best effort); ROS 2's standard override fixes it (read-only; auto, reliable or best_effort):
    # qos_overrides:
    #   /camera/depth_registered/points:
    #     subscription:
    #       reliability: reliable

wrinkle_node:
  ros__parameters:
    # Input organized PointCloud2 (x y z), read-only; remapping (-r) works too.
    cloud_topic: /camera/depth_registered/points
    # Process at most this many frames per second (0: every frame the node can take). Frames are
    # chosen by their stamps (the first of each 1/rate s slot), so keypart_node and wrinkle_node
    # with the same value pick the same frames, also in separate processes [0.0 - 1000.0].
    max_rate_hz: 0.0
    # What clothgrasp/roughness (std_msgs/Float32) carries: entropy (nats) or mean of the vesselness.
    roughness_variant: entropy

grasp_node:
  ros__parameters:
    # Most frames waiting for their other half (key-part mask or wrinkle candidates) [1 - 1000];
    # the oldest is dropped (and counted on /diagnostics) when full.
    cache_size: 10
    # A frame unpaired this long after its first half arrived is dropped and counted (s) [0.01 - 600.0].
    pair_timeout_s: 2.0
