//! NumPy buffers in and out of the core: one helper family that checks an argument
//! (is an ndarray, exact dtype, C-contiguous, aligned, writeable for outputs, exact
//! shape) and hands the core a plain slice over the array's memory. No copies.
//!
//! Errors name the argument: `TypeError` for a non-array or a wrong dtype,
//! `ValueError` for a non-contiguous, unaligned or read-only array, `ShapeError`
//! (a `ValueError`) for a wrong shape, `ValueError` when two buffers of one call
//! overlap.
//!
//! Why the raw slices are sound:
//! - the checks above make `data .. data + len` one valid, aligned, initialised run of
//!   `T` (numpy stores float32 / int32 / uint8 natively);
//! - the pointers are taken with the GIL held, from arrays the caller passed in: the
//!   call holds a reference to each array for its whole duration, so Python cannot
//!   free it, and numpy refuses to resize an array that other references hold
//!   (`resize(refcheck=False)` from another thread during the call is outside what
//!   any extension can defend against);
//! - `&mut` slices never alias: `Buffers` refuses a call whose buffers overlap;
//! - the slices never outlive the call (their lifetime is the arguments' borrow).
//!
//! rust-numpy's borrow tracker would add the aliasing check across threads too, at a
//! cost per call; the hot path (several buffers per timestep) takes the cheap route.

use numpy::npyffi::{NPY_ARRAY_ALIGNED, NPY_ARRAY_WRITEABLE};
use numpy::prelude::*;
use numpy::{dtype, Element, PyUntypedArray};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::error::shape_error;

/// `(16, 8, 3, 3)`, `(16,)`: shapes as Python prints them.
pub fn shape_str(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// The buffers of one call: extracts each argument and refuses overlapping ones.
pub struct Buffers {
    /// (argument, first byte, one past the last byte, writable)
    taken: Vec<(&'static str, usize, usize, bool)>,
}

impl Buffers {
    pub fn new() -> Self {
        Buffers { taken: Vec::new() }
    }

    /// A read-only view of `obj` as `&[T]`.
    pub fn input<'a, T: Element>(
        &mut self,
        obj: &'a Bound<'_, PyAny>,
        name: &'static str,
        shape: &[usize],
    ) -> PyResult<&'a [T]> {
        let (ptr, len) = self.take::<T>(obj, name, shape, false)?;
        // SAFETY: see the module comment; `take` checked dtype, layout and shape.
        Ok(unsafe { std::slice::from_raw_parts(ptr, len) })
    }

    /// A writable view of `obj` as `&mut [T]`.
    #[allow(clippy::mut_from_ref)]
    pub fn output<'a, T: Element>(
        &mut self,
        obj: &'a Bound<'_, PyAny>,
        name: &'static str,
        shape: &[usize],
    ) -> PyResult<&'a mut [T]> {
        let (ptr, len) = self.take::<T>(obj, name, shape, true)?;
        // SAFETY: see the module comment; `take` checked dtype, layout, shape,
        // writeability and that no other buffer of this call overlaps this one.
        Ok(unsafe { std::slice::from_raw_parts_mut(ptr, len) })
    }

    fn take<T: Element>(
        &mut self,
        obj: &Bound<'_, PyAny>,
        name: &'static str,
        shape: &[usize],
        write: bool,
    ) -> PyResult<(*mut T, usize)> {
        let py = obj.py();
        let want = dtype::<T>(py);
        let Ok(arr) = obj.cast::<PyUntypedArray>() else {
            return Err(PyTypeError::new_err(format!(
                "`{name}` must be a numpy.ndarray of dtype {want}, got {}",
                obj.get_type().name()?
            )));
        };
        let got = arr.dtype();
        if !got.is_equiv_to(&want) {
            return Err(PyTypeError::new_err(format!(
                "`{name}` must have dtype {want}, got {got} (allocate it with dtype=np.{want})"
            )));
        }
        if !arr.is_c_contiguous() {
            return Err(PyValueError::new_err(format!(
                "`{name}` must be C-contiguous (use np.ascontiguousarray, or pass the \
                 preallocated buffer itself rather than a strided view)"
            )));
        }
        // SAFETY: `arr` is a live ndarray; reading its flags field is what numpy's own
        // PyArray_FLAGS macro does.
        let (flags, data) = unsafe {
            let raw = &*arr.as_array_ptr();
            (raw.fields.flags, raw.fields.data)
        };
        if flags & NPY_ARRAY_ALIGNED == 0 {
            return Err(PyValueError::new_err(format!("`{name}` is not aligned")));
        }
        if write && flags & NPY_ARRAY_WRITEABLE == 0 {
            return Err(PyValueError::new_err(format!(
                "`{name}` is read-only; the engine writes into it"
            )));
        }
        if arr.shape() != shape {
            return Err(shape_error(
                py,
                format!(
                    "`{name}` must have shape {}, got {}",
                    shape_str(shape),
                    shape_str(arr.shape())
                ),
            ));
        }
        let len: usize = shape.iter().product();
        if len == 0 {
            return Ok((std::ptr::NonNull::<T>::dangling().as_ptr(), 0));
        }
        let start = data as usize;
        let end = start + len * std::mem::size_of::<T>();
        for &(other, s, e, w) in &self.taken {
            if (write || w) && start < e && s < end {
                return Err(PyValueError::new_err(format!(
                    "`{name}` and `{other}` share memory; pass separate buffers"
                )));
            }
        }
        self.taken.push((name, start, end, write));
        Ok((data as *mut T, len))
    }
}
