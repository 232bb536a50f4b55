// The one event stream's fan-out to the pages: the shell (app.js) emits, the pages listen.

const listeners = new Set();

export const bus = {
  on(listener) {
    listeners.add(listener);
    return () => listeners.delete(listener);
  },
  ready: false,
};

export function emit(kind, payload) {
  for (const listener of [...listeners]) {
    try {
      listener(kind, payload);
    } catch (error) {
      console.warn("a page's event handler failed", error);
    }
  }
}
