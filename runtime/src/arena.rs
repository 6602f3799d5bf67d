//! Activation memory shared by every executable on one device.
//!
//! Executables on a device run one after another (a run waits for its outputs before it
//! returns), so their intermediate tensors can live in the same buffers: a frame through
//! three networks needs the activation memory of the largest, not the sum. Each executable
//! plans its own slots by liveness; its largest slot maps to arena slot 0, the next to 1 and
//! so on, and a slot that is too small is replaced by a larger buffer. A replacement bumps
//! `generation`, and executables rebuild their bind groups before their next run (a replaced
//! buffer is freed once the last executable still bound to it has rebuilt). Inputs
//! are not in the arena (they are written before a run, possibly before another network
//! runs), and outputs are copied out within the run that produced them.

pub(crate) struct Arena {
    slots: Vec<wgpu::Buffer>,
    pub(crate) generation: u64,
}

pub(crate) fn storage_buffer(device: &wgpu::Device, label: &str, bytes: u64) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(16).div_ceil(16) * 16,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    })
}

impl Arena {
    pub(crate) fn new() -> Arena {
        Arena { slots: vec![], generation: 0 }
    }

    /// The arena slot for each of `sizes` (an executable's slots), growing the arena so
    /// every slot fits.
    pub(crate) fn lease(&mut self, device: &wgpu::Device, sizes: &[u64]) -> Vec<usize> {
        let mut order: Vec<usize> = (0..sizes.len()).collect();
        order.sort_by_key(|&i| std::cmp::Reverse(sizes[i]));
        let mut slot_of = vec![0; sizes.len()];
        for (rank, &i) in order.iter().enumerate() {
            let need = sizes[i].max(16).div_ceil(16) * 16;
            if rank == self.slots.len() {
                self.slots.push(storage_buffer(device, &format!("arena{rank}"), need));
                self.generation += 1;
            } else if self.slots[rank].size() < need {
                self.slots[rank] = storage_buffer(device, &format!("arena{rank}"), need);
                self.generation += 1;
            }
            slot_of[i] = rank;
        }
        slot_of
    }

    pub(crate) fn buffer(&self, slot: usize) -> &wgpu::Buffer {
        &self.slots[slot]
    }

    /// Bytes of activation memory held for all executables on the device.
    pub(crate) fn bytes(&self) -> u64 {
        self.slots.iter().map(|b| b.size()).sum()
    }
}
