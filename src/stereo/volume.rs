//! A cost volume: `height × width × ndisp`, disparity innermost.

/// Row-major volume, `data[(y * width + x) * ndisp + d]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume<T> {
    pub width: usize,
    pub height: usize,
    pub ndisp: usize,
    /// A constant contained in every cost (guided volumes lift their costs to stay unsigned).
    /// It changes no disparity, but ratio tests such as uniqueness must remove it first.
    pub offset: u32,
    pub data: Vec<T>,
}

/// A large buffer filled with `v`. On Linux the allocation is marked for transparent huge pages
/// before it is first touched: volumes are tens to hundreds of MiB, and faulting them in 4 KiB
/// pages costs more than the matcher itself on a virtual machine (measured: 2.9 s of system time
/// against 1.6 s of user time for three matcher runs on the 741×500 sample).
pub fn big_vec<T: Copy>(len: usize, v: T) -> Vec<T> {
    let mut data: Vec<T> = Vec::with_capacity(len);
    #[cfg(target_os = "linux")]
    {
        let bytes = len * std::mem::size_of::<T>();
        let page = 4096usize;
        let start = (data.as_ptr() as usize).div_ceil(page) * page;
        let end = data.as_ptr() as usize + bytes;
        if bytes >= 1 << 21 && end > start {
            // SAFETY: the range lies inside this Vec's own allocation; MADV_HUGEPAGE only
            // changes how the kernel backs it and never invalidates its contents.
            unsafe {
                libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
            }
        }
    }
    data.resize(len, v);
    data
}

impl<T: Copy> Volume<T> {
    /// The cost curve c(d) at a pixel.
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> &[T] {
        let o = (y * self.width + x) * self.ndisp;
        &self.data[o..o + self.ndisp]
    }

    /// One image row of the volume: `width × ndisp` values.
    #[inline]
    pub fn row(&self, y: usize) -> &[T] {
        let n = self.width * self.ndisp;
        &self.data[y * n..(y + 1) * n]
    }
}

/// A small pool of large buffers, so repeated matcher runs (the GUI, `compare`, GSM runs,
/// benchmarks) reuse memory instead of faulting fresh pages in each time.
pub mod pool {
    use std::sync::Mutex;

    static U16: Mutex<Vec<Vec<u16>>> = Mutex::new(Vec::new());
    static U8: Mutex<Vec<Vec<u8>>> = Mutex::new(Vec::new());
    const KEEP: usize = 3;

    /// Buffer types the pool holds.
    pub trait Pooled: Copy + Default + 'static {
        fn pool() -> &'static Mutex<Vec<Vec<Self>>>;
    }
    impl Pooled for u16 {
        fn pool() -> &'static Mutex<Vec<Vec<u16>>> {
            &U16
        }
    }
    impl Pooled for u8 {
        fn pool() -> &'static Mutex<Vec<Vec<u8>>> {
            &U8
        }
    }

    /// A buffer of `len` values. Its contents are unspecified (recycled data or the default):
    /// callers overwrite every element before reading it.
    pub fn take<T: Pooled>(len: usize) -> Vec<T> {
        let reused = T::pool().lock().ok().and_then(|mut p| {
            let i = p.iter().position(|v| v.capacity() >= len)?;
            Some(p.swap_remove(i))
        });
        match reused {
            Some(mut v) => {
                v.truncate(len);
                v.resize(len, T::default());
                v
            }
            None => super::big_vec(len, T::default()),
        }
    }

    /// Frees every kept buffer.
    pub fn clear() {
        if let Ok(mut p) = U16.lock() {
            p.clear();
        }
        if let Ok(mut p) = U8.lock() {
            p.clear();
        }
    }

    /// Returns a buffer for reuse (the largest few are kept).
    pub fn give<T: Pooled>(v: Vec<T>) {
        if v.capacity() < 1 << 20 {
            return;
        }
        if let Ok(mut p) = T::pool().lock() {
            p.push(v);
            p.sort_by_key(|v| std::cmp::Reverse(v.capacity()));
            p.truncate(KEEP);
        }
    }
}
