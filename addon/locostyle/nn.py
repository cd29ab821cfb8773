"""The neural core from Python: thin wrappers over ``ls_nn.h``.

* :class:`ConvAE` - the convolutional autoencoder of the feature space: motion
  windows ``(n, window, channels)`` <-> feature maps ``(n, window/2, filters)``.
* :class:`VAE` - the VAE over flattened feature maps ``(n, input_dim)``; trained
  with a :class:`StyleTarget` it is the style-conditioned VAE (CVAE).
* :func:`gram_mean` - the normalised Gram matrix averaged over feature maps.

All arrays are float32 numpy arrays in C order.  Results can be written into
caller-provided arrays (``out=``) or newly allocated ones.  Work runs in C with
the GIL released; ``threads`` sets the OpenBLAS threads of a call (default 1).
The training progress callback is ``progress(epoch, step, steps_per_epoch,
losses) -> bool``; a truthy return cancels (``locostyle.Cancelled`` is raised,
the weights of the last completed step are kept, and the exception carries the
per-epoch ``history`` completed so far).  ``params`` is a writable float32 view
of the model's one flat parameter buffer.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._native import Cancelled

ProgressFn = Callable[[int, int, int, Tuple[float, ...]], bool]

__all__ = ["ConvAE", "VAE", "StyleTarget", "gram_mean", "sample_motion", "decode_motion", "Cancelled",
           "VAE_LOSS_NAMES"]

#: Columns of a VAE training history (one row per epoch).
VAE_LOSS_NAMES = ("total", "reconstruction", "kl", "style")


def _floats(name: str, x, ndim: Sequence[int], tail: Tuple[int, ...]) -> np.ndarray:
    """x as a C-contiguous float32 array of shape (n,) + tail (ndim allowed), or ValueError."""
    arr = np.asarray(x)
    if arr.dtype.kind not in "fiub":
        raise ValueError(f"{name} must be numeric, got dtype {arr.dtype}")
    if arr.ndim not in ndim:
        raise ValueError(f"{name} must have shape (n, {', '.join(map(str, tail))}), got {arr.shape}")
    if arr.ndim == len(tail):  # a single item
        arr = arr[None]
    if tuple(arr.shape[1:]) != tail:
        raise ValueError(f"{name} must have shape (n, {', '.join(map(str, tail))}), got {np.shape(x)}")
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def _out(name: str, out: Optional[np.ndarray], shape: Tuple[int, ...]) -> np.ndarray:
    """A writable float32 C-contiguous array of this shape: out, or a new one."""
    if out is None:
        return np.empty(shape, dtype=np.float32)
    if not isinstance(out, np.ndarray) or out.dtype != np.float32 or not out.flags.c_contiguous \
            or not out.flags.writeable:
        raise ValueError(f"{name} must be a writable C-contiguous float32 numpy array")
    if out.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {out.shape}")
    return out


def _check_int(name: str, v, lo: int = 1) -> int:
    if isinstance(v, bool) or int(v) != v or v < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    return int(v)


def _check_progress(progress) -> None:
    if progress is not None and not callable(progress):
        raise ValueError("progress must be callable or None")


def _train_call(fn, history: np.ndarray, args: tuple, progress) -> np.ndarray:
    """Run a native training call; on Cancelled attach the completed epochs' history."""
    epochs_done = [0]

    def wrapped(epoch, step, steps_per_epoch, losses):
        if step >= steps_per_epoch:
            epochs_done[0] = epoch + 1
        return progress(epoch, step, steps_per_epoch, losses) if progress is not None else False

    try:
        fn(*args, wrapped if progress is not None else None, history)
    except Cancelled as exc:
        exc.history = history[: epochs_done[0]].copy()
        raise
    return history


class ConvAE:
    """Convolutional autoencoder (Holden et al. 2016): dropout, 1D convolution
    over time (``channels -> filters``, kernel ``kernel``, zero 'same' padding),
    ReLU, max pooling by 2; the decoder un-pools and convolves back."""

    def __init__(self, channels: int = 66, filters: int = 256, kernel: int = 25, window: int = 60,
                 dropout: float = 0.25, seed: int = 0):
        for name, v in (("channels", channels), ("filters", filters), ("kernel", kernel), ("window", window)):
            _check_int(name, v)
        if kernel % 2 == 0:
            raise ValueError(f"kernel must be odd, got {kernel}")
        if window % 2:
            raise ValueError(f"window must be even, got {window}")
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {dropout}")
        self._h = _native.convae_new(int(channels), int(filters), int(kernel), int(window), float(dropout),
                                     int(seed) & (2**64 - 1))

    # sizes
    @property
    def channels(self) -> int:
        return self._h.config()[0]

    @property
    def filters(self) -> int:
        return self._h.config()[1]

    @property
    def kernel(self) -> int:
        return self._h.config()[2]

    @property
    def window(self) -> int:
        return self._h.config()[3]

    @property
    def dropout(self) -> float:
        return self._h.config()[4]

    @property
    def config(self) -> dict:
        """The sizes as a dict (the constructor's keyword arguments without seed)."""
        c = self._h.config()
        return {"channels": c[0], "filters": c[1], "kernel": c[2], "window": c[3], "dropout": c[4]}

    @property
    def num_params(self) -> int:
        return self._h.num_params()

    @property
    def params(self) -> np.ndarray:
        """Writable float32 view of all parameters (keeps the model alive)."""
        return np.frombuffer(self._h, dtype=np.float32)

    def train(self, data, epochs: int, batch_size: int = 32, learning_rate: float = 1e-3, seed: int = 0,
              threads: int = 1, progress: Optional[ProgressFn] = None, style=None, l1: float = 0.0,
              grad_clip: float = 0.0, beta1: float = 0.9, beta2: float = 0.999, eps: float = 1e-8) -> np.ndarray:
        """Train on windows ``data (n, window, channels)``; returns the mean
        reconstruction loss of each epoch, shape ``(epochs,)``."""
        if style is not None:
            raise ValueError("ConvAE.train takes no style target (style applies to VAE.train)")
        c = self._h.config()
        x = _floats("data", data, (3,), (c[3], c[0]))
        epochs = _check_int("epochs", epochs, 0)
        batch_size = _check_int("batch_size", batch_size)
        threads = _check_int("threads", threads)
        if not learning_rate > 0:
            raise ValueError(f"learning_rate must be > 0, got {learning_rate}")
        _check_progress(progress)
        history = np.zeros(epochs, dtype=np.float32)
        args = (x, x.shape[0], epochs, batch_size, float(learning_rate), float(beta1), float(beta2), float(eps),
                float(l1), float(grad_clip), int(seed) & (2**64 - 1), threads)
        return _train_call(self._h.convae_train, history, args, progress)

    def encode(self, x, out: Optional[np.ndarray] = None, threads: int = 1) -> np.ndarray:
        """Feature maps ``(n, window/2, filters)`` of windows ``x (n, window, channels)`` (no dropout)."""
        c = self._h.config()
        xa = _floats("x", x, (2, 3), (c[3], c[0]))
        y = _out("out", out, (xa.shape[0], c[3] // 2, c[1]))
        self._h.convae_encode(xa, xa.shape[0], y, _check_int("threads", threads))
        return y

    def decode(self, y, out: Optional[np.ndarray] = None, threads: int = 1) -> np.ndarray:
        """Windows ``(n, window, channels)`` decoded from feature maps ``y (n, window/2, filters)``."""
        c = self._h.config()
        ya = _floats("y", y, (2, 3), (c[3] // 2, c[1]))
        x = _out("out", out, (ya.shape[0], c[3], c[0]))
        self._h.convae_decode(ya, ya.shape[0], x, _check_int("threads", threads))
        return x

    def reconstruct(self, x, out: Optional[np.ndarray] = None, threads: int = 1) -> np.ndarray:
        """decode(encode(x))."""
        return self.decode(self.encode(x, threads=threads), out=out, threads=threads)


@dataclass
class StyleTarget:
    """The CVAE's style constraint: pull the Gram of the decoder output (read
    as ``time x channels``) toward ``gram`` with weight ``alpha``; the style
    term sees the batch's posterior z plus ``prior_samples`` prior draws."""

    gram: np.ndarray
    time: Optional[int] = None
    alpha: float = 200.0
    prior_samples: int = 0
    #: pull the batch's mean Gram to the target (True) instead of every sample's (the
    #: paper's per-sample loss, False); see ls_style_target.batch_mean
    batch_mean: bool = False


class VAE:
    """Variational autoencoder over vectors of ``input_dim`` (flattened feature
    maps): tanh encoder ``hidden``, a ``latent``-d Gaussian, mirrored tanh
    decoder and a linear output.  With a style target it trains as the CVAE."""

    def __init__(self, input_dim: int = 7680, hidden: Sequence[int] = (512, 256, 128), latent: int = 32,
                 seed: int = 0):
        _check_int("input_dim", input_dim)
        _check_int("latent", latent)
        hidden = tuple(hidden)
        if not 1 <= len(hidden) <= 8:
            raise ValueError(f"hidden must have 1..8 layer widths, got {hidden}")
        for w in hidden:
            _check_int("hidden width", w)
        self._h = _native.vae_new(int(input_dim), tuple(int(w) for w in hidden), int(latent),
                                  int(seed) & (2**64 - 1))

    @property
    def input_dim(self) -> int:
        return self._h.config()[0]

    @property
    def hidden(self) -> Tuple[int, ...]:
        return tuple(self._h.config()[1])

    @property
    def latent(self) -> int:
        return self._h.config()[2]

    @property
    def config(self) -> dict:
        """The sizes as a dict (the constructor's keyword arguments without seed)."""
        c = self._h.config()
        return {"input_dim": c[0], "hidden": list(c[1]), "latent": c[2]}

    @property
    def num_params(self) -> int:
        return self._h.num_params()

    @property
    def params(self) -> np.ndarray:
        """Writable float32 view of all parameters (keeps the model alive)."""
        return np.frombuffer(self._h, dtype=np.float32)

    def copy_params_from(self, other: "VAE") -> None:
        """Copy every parameter of ``other`` (same sizes): the CVAE warm start."""
        if not isinstance(other, VAE):
            raise ValueError("copy_params_from needs a VAE")
        if other.config != self.config:
            raise ValueError(f"copy_params_from: sizes differ ({other.config} vs {self.config})")
        self._h.vae_copy_params(other._h)

    def _style_args(self, style, style_alpha: Optional[float], prior_samples: Optional[int]):
        if style is None:
            return (None, 0, 0, 0.0, 0, 0)
        if isinstance(style, dict):
            style = StyleTarget(**style)
        if not isinstance(style, StyleTarget):
            style = StyleTarget(gram=style)
        g = np.ascontiguousarray(style.gram, dtype=np.float32)
        if g.ndim != 2 or g.shape[0] != g.shape[1]:
            raise ValueError(f"style gram must be a square (channels, channels) matrix, got {g.shape}")
        ch = g.shape[0]
        d = self.input_dim
        t = style.time if style.time is not None else d // ch
        if t * ch != d:
            raise ValueError(f"style gram of {ch} channels x time {t} does not match input_dim {d}")
        if not np.all(np.isfinite(g)):
            raise ValueError("style gram contains NaN or infinite values")
        alpha = float(style.alpha if style_alpha is None else style_alpha)
        prior = int(style.prior_samples if prior_samples is None else prior_samples)
        if alpha < 0 or prior < 0:
            raise ValueError("style alpha and prior_samples must be >= 0")
        return (g, int(t), int(ch), alpha, prior, int(bool(style.batch_mean)))

    def train(self, data, epochs: int, batch_size: int = 32, learning_rate: float = 1e-4, seed: int = 0,
              threads: int = 1, progress: Optional[ProgressFn] = None,
              style: Union[None, StyleTarget, dict, np.ndarray] = None, style_alpha: Optional[float] = None,
              prior_samples: Optional[int] = None, grad_clip: float = 0.0, beta1: float = 0.9,
              beta2: float = 0.999, eps: float = 1e-8, precision: str = "auto") -> np.ndarray:
        """Train on ``data (n, input_dim)`` (feature maps ``(n, time, channels)``
        are flattened).  ``style`` (a :class:`StyleTarget`, a dict of its fields
        or a Gram matrix) turns it into the CVAE.  Returns the per-epoch means of
        the losses, shape ``(epochs, 4)``: total, reconstruction, KL, style.

        ``precision``: ``"fp32"``; ``"bf16"``, where the layers with at least
        1 M weights (the two 7680 x 512 layers) multiply bfloat16-rounded
        operands with float32 sums while weights, gradients and Adam state stay
        float32 (needs a CPU with AVX512-BF16 and ``threads=1``, see
        :func:`bf16_available`); ``"auto"`` (default): the faster of the two
        on this CPU for these sizes, measured once and cached
        (:mod:`locostyle.precision`); ``last_precision`` then tells which."""
        d = self.input_dim
        arr = np.asarray(data)
        if arr.ndim == 3 and arr.shape[1] * arr.shape[2] == d:
            arr = arr.reshape(arr.shape[0], d)
        x = _floats("data", arr, (2,), (d,))
        epochs = _check_int("epochs", epochs, 0)
        batch_size = _check_int("batch_size", batch_size)
        threads = _check_int("threads", threads)
        if not learning_rate > 0:
            raise ValueError(f"learning_rate must be > 0, got {learning_rate}")
        _check_progress(progress)
        g, t, ch, alpha, prior, batch_mean = self._style_args(style, style_alpha, prior_samples)
        history = np.zeros((epochs, 4), dtype=np.float32)
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
        if precision == "auto":
            from . import precision as _precision
            self.last_choice = _precision.choose(d, self.hidden, self.latent, batch_size,
                                                 g is not None, threads)
            precision = self.last_choice["path"]
        #: the product path of the last training call ("fp32" or "bf16")
        self.last_precision = precision
        args = (x, x.shape[0], g, t, ch, alpha, prior, batch_mean, epochs, batch_size, float(learning_rate), float(beta1),
                float(beta2), float(eps), float(grad_clip), int(seed) & (2**64 - 1), threads,
                PRECISIONS[precision])
        return _train_call(self._h.vae_train, history, args, progress)

    def encode(self, x, out: Optional[Tuple[np.ndarray, np.ndarray]] = None,
               threads: int = 1) -> Tuple[np.ndarray, np.ndarray]:
        """Posterior ``(mu, logvar)``, each ``(n, latent)``, of ``x (n, input_dim)``
        (written into ``out = (mu, logvar)`` when given)."""
        d, lat = self.input_dim, self.latent
        arr = np.asarray(x)
        if arr.ndim == 3 and arr.shape[1] * arr.shape[2] == d:
            arr = arr.reshape(arr.shape[0], d)
        xa = _floats("x", arr, (1, 2), (d,))
        if out is not None and (not isinstance(out, (tuple, list)) or len(out) != 2):
            raise ValueError("out must be a pair of arrays (mu, logvar)")
        mu = _out("out[0]", out[0] if out is not None else None, (xa.shape[0], lat))
        logvar = _out("out[1]", out[1] if out is not None else None, (xa.shape[0], lat))
        self._h.vae_encode(xa, xa.shape[0], mu, logvar, _check_int("threads", threads))
        return mu, logvar

    def decode(self, z, out: Optional[np.ndarray] = None, threads: int = 1) -> np.ndarray:
        """Decoder output ``(n, input_dim)`` for latents ``z (n, latent)``."""
        za = _floats("z", z, (1, 2), (self.latent,))
        x = _out("out", out, (za.shape[0], self.input_dim))
        self._h.vae_decode(za, za.shape[0], x, _check_int("threads", threads))
        return x

    def sample(self, n: int, seed: int = 0, out: Optional[np.ndarray] = None, threads: int = 1) -> np.ndarray:
        """``n`` samples from the prior: z ~ N(0, I) with this seed, decoded: ``(n, input_dim)``."""
        n = _check_int("n", n, 0)
        x = _out("out", out, (n, self.input_dim))
        self._h.vae_sample(n, int(seed) & (2**64 - 1), x, _check_int("threads", threads))
        return x

    def reconstruct(self, x, out: Optional[np.ndarray] = None, threads: int = 1) -> np.ndarray:
        """decode(mu(x)): the deterministic reconstruction."""
        mu, _ = self.encode(x, threads=threads)
        return self.decode(mu, out=out, threads=threads)


#: ``VAE.train(precision=...)`` names and their codes in the native core.
PRECISIONS = {"auto": 0, "fp32": 1, "bf16": 2}


def bf16_available() -> bool:
    """Whether this CPU runs ``VAE.train(precision="bf16")`` (AVX512-BF16); with
    ``"auto"`` training uses bf16 exactly when this is true and ``threads == 1``."""
    return bool(_native.bf16_available())


def gram_mean(y) -> np.ndarray:
    """Normalised Gram ``(channels, channels)`` of feature maps ``y (n, time,
    channels)`` (or one map ``(time, channels)``), averaged over the maps:
    ``mean_i (1/time) sum_t y_it y_it^T``."""
    arr = np.asarray(y)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or min(arr.shape) < 1:
        raise ValueError(f"y must have shape (n, time, channels) or (time, channels), got {np.shape(y)}")
    arr = np.ascontiguousarray(arr, dtype=np.float32)
    n, t, c = arr.shape
    out = np.empty((c, c), np.float32)
    _native.gram_mean(arr, n, t, c, out)
    return out


def _motion_pair(vae: "VAE", convae: ConvAE) -> Tuple[int, int]:
    if not isinstance(vae, VAE) or not isinstance(convae, ConvAE):
        raise ValueError("need a VAE and a ConvAE")
    c = convae.config
    if vae.input_dim != (c["window"] // 2) * c["filters"]:
        raise ValueError(f"the VAE's input_dim {vae.input_dim} is not the ConvAE's (window/2) x filters "
                         f"= {(c['window'] // 2) * c['filters']}")
    return c["window"], c["channels"]


def sample_motion(vae: "VAE", convae: ConvAE, n: int, seed: int = 0, out: Optional[np.ndarray] = None,
                  threads: int = 1) -> np.ndarray:
    """``n`` motion windows ``(n, window, channels)`` sampled from the VAE's prior and
    decoded by the VAE and ConvAE decoders in one native call (equal, up to float
    rounding, to ``convae.decode(vae.sample(n, seed))``; for large n the two linear
    stages are composed, which halves the work)."""
    window, channels = _motion_pair(vae, convae)
    n = _check_int("n", n, 0)
    x = _out("out", out, (n, window, channels))
    _native.sample_motion(vae._h, convae._h, n, int(seed) & (2**64 - 1), x, _check_int("threads", threads))
    return x


def decode_motion(vae: "VAE", convae: ConvAE, z, out: Optional[np.ndarray] = None,
                  threads: int = 1) -> np.ndarray:
    """Motion windows ``(n, window, channels)`` for latents ``z (n, latent)``:
    ``convae.decode(vae.decode(z))`` in one native call."""
    window, channels = _motion_pair(vae, convae)
    za = _floats("z", z, (1, 2), (vae.latent,))
    x = _out("out", out, (za.shape[0], window, channels))
    _native.decode_motion(vae._h, convae._h, za, za.shape[0], x, _check_int("threads", threads))
    return x
