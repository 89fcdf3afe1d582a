"""Camera maths of the simulator: OpenGL matrices from a pinhole ``K``, and the floor layer.

No rclpy, no PyBullet. TinyRenderer shades every covered pixel in software, so a floor that
fills the image costs ~30 ms per 400 x 300 frame; the floor is a plane, though, whose image is
a homography of its texture. :class:`FloorLayer` draws it (and the sky) with one
``cv2.warpPerspective`` per frame and gives the depth of every pixel along the optical axis, so
the objects TinyRenderer draws (robot, target) are composited over it with a true depth test.

Pixel convention: the pinhole pixel (u, v) has u to the right, v down, pixel centres at
integer coordinates, as in ``K`` of the camera info.
"""

import cv2
import numpy as np

from head_kinematics.transforms import invert_transform

__all__ = [
    'projection_matrix_from_K',
    'view_matrix_from_camera2world',
    'depth_from_gl_buffer',
    'floor_texture',
    'checkerboard_texture',
    'FloorLayer',
    'SKY_RGB',
]

#: Colour of the empty background (no red in it, so a red-blob detector is not fooled).
SKY_RGB = (205, 215, 230)

# Optical frame (x right, y down, z forward) -> OpenGL eye frame (x right, y up, z backward).
_GL_FROM_OPTICAL = np.diag([1.0, -1.0, -1.0, 1.0])


def projection_matrix_from_K(K, width, height, near, far):
    """OpenGL projection (16 floats, column-major) that reproduces the pinhole ``K`` (px).

    A point at pinhole pixel (u, v) lands on column u, row v (row 0 at the top) of the image
    PyBullet's TinyRenderer returns; ``near`` / ``far`` are the clip distances (m).
    """
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)):
        raise ValueError(f'K must be a finite 3 x 3 matrix, got shape {K.shape}')
    if not 0.0 < near < far:
        raise ValueError(f'need 0 < near < far, got near={near!r}, far={far!r}')
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    P = np.zeros((4, 4))
    # TinyRenderer samples column i at x_ndc = 2 i / W - 1 and row r (0 at the top) at
    # y_ndc = 1 - 2 (r + 1) / H (measured on rendered spheres against the pinhole model).
    P[0, 0] = 2.0 * fx / width
    P[0, 2] = 1.0 - 2.0 * cx / width
    P[1, 1] = 2.0 * fy / height
    P[1, 2] = 2.0 * (cy + 1.0) / height - 1.0
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return tuple(P.T.reshape(-1))


def view_matrix_from_camera2world(camera2world):
    """OpenGL view matrix (16 floats, column-major) of an optical frame pose in ``world``."""
    view = _GL_FROM_OPTICAL @ invert_transform(np.asarray(camera2world, dtype=float))
    return tuple(view.T.reshape(-1))


def depth_from_gl_buffer(buffer, near, far):
    """Depth (m, along the optical axis) of an OpenGL depth buffer in [0, 1]; inf where 1."""
    buffer = np.asarray(buffer, dtype=np.float64)
    with np.errstate(divide='ignore'):
        depth = far * near / (far - (far - near) * buffer)
    return np.where(buffer >= 1.0, np.inf, depth)


def floor_texture(texels_per_square=128, line=3):
    """One repeat tile (2 x 2 squares) of the floor: grey / blue checker with dark grout lines.

    RGB uint8 of shape (2 n, 2 n, 3); no red in it, so a red-blob detector is not fooled.
    """
    n = int(texels_per_square)
    idx = np.arange(2 * n) // n
    check = (idx[:, None] + idx[None, :]) % 2 == 0
    img = np.empty((2 * n, 2 * n, 3), np.uint8)
    img[check] = (150, 155, 165)
    img[~check] = (70, 95, 140)
    edge = (np.arange(2 * n) % n) < line
    img[edge, :] = (45, 50, 60)
    img[:, edge] = (45, 50, 60)
    return img


def checkerboard_texture(squares=(7, 5), px=32, border=1):
    """RGB uint8 image of a printed black / white checkerboard with a white border of squares."""
    nx, ny = squares
    ix = np.arange((nx + 2 * border) * px) // px - border
    iy = np.arange((ny + 2 * border) * px) // px - border
    black = (ix[None, :] + iy[:, None]) % 2 == 0
    inside = (ix[None, :] >= 0) & (ix[None, :] < nx) & (iy[:, None] >= 0) & (iy[:, None] < ny)
    img = np.full((len(iy), len(ix), 3), 245, np.uint8)
    img[black & inside] = 20
    return img


class FloorLayer:
    """The textured floor plane z = 0 of ``world`` and the sky, as one camera sees them.

    Parameters
    ----------
    K : array (3, 3)
        Pinhole intrinsics, px.
    width, height : int
        Image size, px.
    square : float
        Side of one checker square on the floor, m.
    extent : float
        The floor ends this far (m) from the camera, measured along the optical axis; beyond
        it (and above the horizon) is sky.
    haze : float
        Beyond this depth (m) the floor is drawn in the texture's mean colour: its squares
        would be smaller than a pixel there and alias into flickering moire.
    """

    def __init__(self, K, width, height, square=0.5, extent=25.0, haze=12.0, texture=None):
        self.K = np.asarray(K, dtype=float)
        self.width = int(width)
        self.height = int(height)
        self.extent = float(extent)
        self.haze = float(haze)
        self.texture = floor_texture() if texture is None else np.ascontiguousarray(texture)
        self._haze = np.empty((self.height, self.width, 3), np.uint8)
        self._haze[:] = self.texture.reshape(-1, 3).mean(axis=0).round().astype(np.uint8)
        tex_n = self.texture.shape[0]
        a = 2.0 * square / tex_n  # m per texel
        # Texel (i, j) (centre at integers) -> floor (X, Y): tile origin at the world origin.
        self._floor_from_texel = np.array([[a, 0.0, 0.5 * a], [0.0, a, 0.5 * a],
                                           [0.0, 0.0, 1.0]])
        self._K_inv = np.linalg.inv(self.K)
        self._u = np.arange(self.width, dtype=np.float32)
        self._v = np.arange(self.height, dtype=np.float32)[:, None]
        self._sky = np.empty((self.height, self.width, 3), np.uint8)
        self._sky[:] = SKY_RGB

    def render(self, camera2world):
        """``(rgb, depth)``: floor and sky image (H, W, 3) uint8, floor depth (m, inf = sky)."""
        T = np.asarray(camera2world, dtype=float)
        R, t = T[:3, :3], T[:3, 3]
        if t[2] <= 0.0:
            return self._sky.copy(), np.full((self.height, self.width), np.inf)
        # World z of the ray through each pixel, per unit of optical depth: linear in (u, v).
        a = (R[2, :] @ self._K_inv).astype(np.float32)
        dz = a[0] * self._u + (a[1] * self._v + a[2])
        # Floor depth -t_z / dz where the ray goes down and meets the floor within the extent.
        floor_hit = dz < (-t[2] / self.extent)
        with np.errstate(divide='ignore'):
            depth = np.where(floor_hit, np.float32(-t[2]) / dz, np.float32(np.inf))
        # Floor (X, Y, 1) -> pixel: K R^T [e_x, e_y, -t].
        Rt = R.T
        img_from_floor = self.K @ np.column_stack([Rt[:, 0], Rt[:, 1], -Rt @ t])
        img_from_texel = img_from_floor @ self._floor_from_texel
        # Nearest texel: a texel is 4 mm of floor, under a pixel from 1 m away on.
        floor = cv2.warpPerspective(self.texture, img_from_texel, (self.width, self.height),
                                    flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_WRAP)
        np.copyto(floor, self._haze, where=(dz > (-t[2] / self.haze))[:, :, None])
        np.copyto(floor, self._sky, where=~floor_hit[:, :, None])
        return floor, depth
