"""Datasets: the KITTI layout (:mod:`vodrnn.datasets.kitti`) and the synthetic KITTI (:mod:`.synthetic`)."""

#: Height of KITTI's camera 0 above the road [m] (the recording car's setup; the synthetic camera's too).
CAMERA_HEIGHT_M = 1.65
