//! A buffer whose clone keeps its capacity.

/// A `Vec` filled afresh within the capacity reserved when it was built: its clone reserves
/// the same capacity (a plain `Vec` clone has only its length), so that a clone of a
/// runtime does not allocate where the original would not (the per-sample steps allocate
/// nothing).
///
/// ```
/// use dh_core::reserved::Reserved;
/// let mut v: Reserved<u32> = Reserved::with_capacity(8);
/// v.push(1);
/// assert!(v.clone().capacity() >= 8);
/// ```
#[derive(Debug, PartialEq)]
pub struct Reserved<T>(Vec<T>);

impl<T> Reserved<T> {
    /// An empty buffer with room for `n` entries.
    pub fn with_capacity(n: usize) -> Self {
        Self(Vec::with_capacity(n))
    }
}

impl<T: Clone> Clone for Reserved<T> {
    fn clone(&self) -> Self {
        let mut v = Vec::with_capacity(self.0.capacity());
        v.extend_from_slice(&self.0);
        Self(v)
    }
}

impl<T> std::ops::Deref for Reserved<T> {
    type Target = Vec<T>;
    fn deref(&self) -> &Vec<T> {
        &self.0
    }
}

impl<T> std::ops::DerefMut for Reserved<T> {
    fn deref_mut(&mut self) -> &mut Vec<T> {
        &mut self.0
    }
}

impl<'a, T> IntoIterator for &'a Reserved<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}
