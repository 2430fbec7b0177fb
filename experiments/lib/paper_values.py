"""The paper's Tables I-X (Gribble et al.), as the decimal-restored values of its text.

Source: the paper's tables, read with the decimal points the OCR dropped restored (the
reading and its checks against ratios the text states are documented with the seed
material of this project). Frame rates are frames per second on the paper's machine:
8 dual-core 2.4 GHz Opterons (16 cores), 1024x1024 unless a table says otherwise.
"""

from __future__ import annotations

DATASETS = ("Cylinder", "JP8", "Bullet", "Thunder", "Foam", "BulletTorso")
PAPER_MACHINE = "8 dual-core 2.4 GHz Opterons (16 cores), 64 GB, < 155 GFLOPS peak"

TABLE_I = {  # particles, data size, fps (16 threads, 8x8 packets, Lambertian)
    "Cylinder": (212_980, "6.50 MB", 100.20),
    "JP8": (815_345, "21.77 MB", 99.88),
    "Bullet": (2_100_000, "47.75 MB", 126.93),
    "Thunder": (2_800_000, "86.33 MB", 40.86),
    "Foam": (7_200_000, "136.52 MB", 14.34),
    "BulletTorso": (34_900_000, "1.04 GB", 18.31),
}

TABLE_II = {  # fps, single thread, packets 2x2 4x4 8x8 16x16
    "Cylinder": (3.99, 6.94, 7.29, 4.32),
    "JP8": (2.78, 5.92, 8.10, 5.93),
    "Bullet": (4.26, 8.04, 9.42, 6.41),
    "Thunder": (2.96, 3.80, 2.95, 1.32),
    "Foam": (1.37, 1.65, 0.98, 0.25),
    "BulletTorso": (1.42, 1.83, 1.32, 0.43),
}
TABLE_II_PACKETS = (2, 4, 8, 16)

TABLE_III = {  # fps, single thread: 1024^2 4x4, 1024^2 8x8, 2048^2 8x8, 2048^2 16x16, ratio
    "Cylinder": (6.83, 7.25, 2.95, 2.32, 0.41),
    "JP8": (5.84, 8.06, 3.04, 2.91, 0.38),
    "Bullet": (8.01, 9.37, 3.32, 2.97, 0.35),
    "Thunder": (3.56, 2.79, 1.74, 0.98, 0.49),
    "Foam": (1.57, 0.95, 0.74, 0.31, 0.47),
    "BulletTorso": (1.79, 1.30, 0.90, 0.46, 0.50),
}

TABLE_IV = {  # ms, 8 threads: std insert, merge, mcell, total; sc insert, merge, mcell, total; x
    "Cylinder": (3.42, 11.33, 15.11, 32.88, 1.67, 8.09, 6.86, 18.79, 1.75),
    "JP8": (9.16, 43.23, 54.12, 116.77, 5.35, 25.57, 23.88, 62.10, 1.88),
    "Bullet": (34.76, 308.99, 166.88, 546.11, 11.77, 80.77, 44.81, 159.75, 3.42),
    "Thunder": (31.90, 187.61, 178.64, 428.69, 15.79, 131.13, 98.66, 271.69, 1.58),
    "Foam": (77.28, 364.08, 491.54, 1023.89, 39.34, 233.06, 235.41, 566.44, 1.81),
    "BulletTorso": (758.85, 6541.34, 3041.65, 10961.80, 191.29, 1254.40, 830.86, 2560.25, 4.28),
}

TABLE_V = {  # fps, single thread: standard grid, sphere-center grid, speed-up
    "Cylinder": (6.58, 7.29, 1.11),
    "JP8": (7.91, 8.10, 1.02),
    "Bullet": (9.21, 9.42, 1.02),
    "Thunder": (2.37, 2.95, 1.24),
    "Foam": (0.81, 0.98, 1.21),
    "BulletTorso": (1.04, 1.32, 1.27),
}

TABLE_VI = {  # one frame: potential packet/sphere tests, skipped, % culled
    "Cylinder": (219_470, 135_722, 61.84),
    "JP8": (284_990, 231_832, 81.34),
    "Bullet": (161_938, 108_858, 67.22),
    "Thunder": (593_191, 346_076, 58.34),
    "Foam": (2_120_452, 1_179_271, 55.61),
    "BulletTorso": (925_835, 355_538, 38.40),
}

TABLE_VII = {  # fps, 16 threads: no culling, culling, speed-up
    "Cylinder": (71.04, 99.16, 1.40),
    "JP8": (59.13, 99.79, 1.68),
    "Bullet": (87.20, 123.37, 1.41),
    "Thunder": (29.22, 40.78, 1.40),
    "Foam": (9.64, 14.21, 1.47),
    "BulletTorso": (15.69, 18.31, 1.17),
}

TABLE_VIII = {  # % kept, fps: PR culling without macrocells, with macrocells, preprocessed
    "Thunder": (43.00, 14.23, 43.06, 59.55),
    "BulletTorso": (34.17, 3.17, 11.18, 25.49),
}

TABLE_IX = {  # fps: no shadows, 2x2, 4x4, 8x8 (light: 5 % of the bounding box's solid angle)
    "Cylinder": (100.20, 14.91, 10.47, 5.34),
    "JP8": (99.88, 16.31, 12.21, 6.65),
    "Bullet": (126.93, 19.55, 13.69, 6.56),
    "Thunder": (40.86, 14.07, 10.74, 6.45),
    "Foam": (14.34, 4.38, 2.51, 1.17),
    "BulletTorso": (18.30, 7.39, 6.09, 3.82),
}

TABLE_X = {  # fps: CGT, RTRT single-ray grid (Bigler et al.), GPU impostors (GeForce 7800 GT)
    "Cylinder": (100.20, 12.60, 5.78),
    "JP8": (99.88, 6.90, 17.40),
    "Bullet": (126.93, 11.90, 2.56),
    "Thunder": (40.86, 14.90, 8.10),
    "Foam": (14.33, 6.40, 2.04),
    "BulletTorso": (18.31, 13.50, 1.56),
}

SETTINGS = {"lambda": 1.0, "macrocell": 6, "packet": 8}  # what the paper settled on
