//! A scratch buffer whose clone keeps its capacity.

/// A `Vec` filled afresh every step within the capacity reserved at build: its clone
/// reserves the same capacity (a plain `Vec` clone has only its length), so that a cloned
/// search does not allocate where the original would not.
#[derive(Debug, PartialEq)]
pub(crate) struct Scratch<T>(Vec<T>);

impl<T> Scratch<T> {
    /// An empty buffer with room for `n` entries.
    pub(crate) fn with_capacity(n: usize) -> Self {
        Self(Vec::with_capacity(n))
    }
}

impl<T: Clone> Clone for Scratch<T> {
    fn clone(&self) -> Self {
        let mut v = Vec::with_capacity(self.0.capacity());
        v.extend_from_slice(&self.0);
        Self(v)
    }
}

impl<T> std::ops::Deref for Scratch<T> {
    type Target = Vec<T>;
    fn deref(&self) -> &Vec<T> {
        &self.0
    }
}

impl<T> std::ops::DerefMut for Scratch<T> {
    fn deref_mut(&mut self) -> &mut Vec<T> {
        &mut self.0
    }
}

impl<'a, T> IntoIterator for &'a Scratch<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}
