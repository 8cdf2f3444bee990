"""An indexed binary min-heap per replica, as Taichi functions (the relaxation's queue).

Replica b owns its stretch of the flat arrays hkey (keys), hnode (the node at each heap
slot) and hpos (each node's slot, -1 outside the heap), from its offset o in the padded
layout (layout.py), and hsize[b], its size. The key is f = g + h in the search, h in the
repair. Built per precision `fp` by `heap_funcs`, like the kernels that use it.
"""
import taichi as ti

__all__ = ["heap_funcs"]


def heap_funcs(fp):
    """(heap_set, heap_pop) as ti.funcs for keys of precision fp."""
    INF = float("inf")

    # The sifts move a hole instead of swapping: the moving entry is written once, where it
    # stops, and each entry it passes once; the comparisons are a swapping sift's, so every
    # entry ends where a swapping sift puts it (the heap, and the order of ties, unchanged).
    @ti.func
    def sift_up(o, k0, key, node, hkey: ti.template(), hnode: ti.template(),
                hpos: ti.template()):
        """Place (key, node) at slot k0 or above it."""
        k = k0
        while k > 0:
            parent = (k - 1) // 2
            kp = hkey[o + parent]
            if key < kp:
                np_ = hnode[o + parent]
                hkey[o + k] = kp
                hnode[o + k] = np_
                hpos[o + np_] = k
                k = parent
            else:
                break
        hkey[o + k] = key
        hnode[o + k] = node
        hpos[o + node] = k

    @ti.func
    def sift_down(o, k0, size, key, node, hkey: ti.template(), hnode: ti.template(),
                  hpos: ti.template()):
        """Place (key, node) at slot k0 or below it, in a heap of `size` entries."""
        k = k0
        while 2 * k + 1 < size:
            child = 2 * k + 1
            kc = hkey[o + child]
            if child + 1 < size:
                kc2 = hkey[o + child + 1]
                if kc2 < kc:
                    child += 1
                    kc = kc2
            if kc < key:
                nc = hnode[o + child]
                hkey[o + k] = kc
                hnode[o + k] = nc
                hpos[o + nc] = k
                k = child
            else:
                break
        hkey[o + k] = key
        hnode[o + k] = node
        hpos[o + node] = k

    @ti.func
    def heap_set(b, o, node, key, hkey: ti.template(), hnode: ti.template(), hpos: ti.template(),
                 hsize: ti.template()):
        """Insert node with `key`, or move it to `key` if already queued."""
        k = hpos[o + node]
        if k < 0:
            if key < ti.cast(INF, fp):      # an unknown node waits outside the heap
                k = hsize[b]
                hsize[b] += 1
                sift_up(o, k, key, node, hkey, hnode, hpos)
        else:
            if key < hkey[o + k]:
                sift_up(o, k, key, node, hkey, hnode, hpos)
            else:
                sift_down(o, k, hsize[b], key, node, hkey, hnode, hpos)

    @ti.func
    def heap_pop(b, o, hkey: ti.template(), hnode: ti.template(), hpos: ti.template(),
                 hsize: ti.template()):
        node = hnode[o]
        hpos[o + node] = -1
        last = hsize[b] - 1
        hsize[b] = last
        if last > 0:
            sift_down(o, 0, last, hkey[o + last], hnode[o + last], hkey, hnode, hpos)
        return node

    return heap_set, heap_pop
