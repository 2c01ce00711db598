// Undo and redo over snapshots of the tag list (a 10 s line has ~100 tags: copies are cheap).

export class History {
  constructor(limit = 500) {
    this.past = [];
    this.future = [];
    this.limit = limit;
  }

  // Call with the state before a change.
  push(snapshot) {
    this.past.push(structuredClone(snapshot));
    if (this.past.length > this.limit) this.past.shift();
    this.future = [];
  }

  undo(current) {
    if (!this.past.length) return null;
    this.future.push(structuredClone(current));
    return this.past.pop();
  }

  redo(current) {
    if (!this.future.length) return null;
    this.past.push(structuredClone(current));
    return this.future.pop();
  }
}
