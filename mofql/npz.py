"""`npz_bytes(**arrays)`: a compressed `.npz` archive (what `numpy.savez_compressed` writes,
read back by `numpy.load`) whose bytes depend on the arrays alone. numpy stamps each member
with the time it was written, so two saves of equal arrays a second apart differ; here every
member carries the zip format's first date, 1980-01-01."""

from __future__ import annotations

import io
import zipfile

import numpy as np

_EPOCH = (1980, 1, 1, 0, 0, 0)


def npz_bytes(**arrays: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            member = zipfile.ZipInfo(f"{name}.npy", date_time=_EPOCH)
            member.compress_type = zipfile.ZIP_DEFLATED
            with archive.open(member, "w", force_zip64=True) as out:
                np.lib.format.write_array(out, np.asanyarray(array), allow_pickle=False)
    return buffer.getvalue()
