//! PNG plots of traces and Bode diagrams (being written).
